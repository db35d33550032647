//! Command-line interface. Exit codes ([`beco::error::ErrorKind`]): 0 success, 1
//! internal failure, 2 usage error (bad flags, unknown point, an output that is an
//! input), 3 data error (a spec or record that cannot be used), 4 a run that completed
//! without some of its inputs (`qualify`, `batch`), 5 an output that cannot be written.

mod batch;
mod deconvolve;
mod derive;
mod frf;
mod identify;
mod modes;
mod qualify;
mod replay;
mod sensors;
mod simulate;
mod slurm;
mod srs;
mod stages;
mod synth;
mod tune;
mod update;

use anyhow::Result;
use beco::error::ErrorKind;
use beco::model::{LoadOptions, Model};
use beco::plot::FigureFile;
use beco::shock::SrsSettings;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "beco",
    version,
    about = "Launch-vehicle torsional dynamics and flight-data interpretation (NASA/JPL TM 33-277)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Free-free torsional modes of a model spec.
    Modes(modes::Args),
    /// A component's derivation (survey data, engine models) and its equivalent branches.
    Derive(derive::Args),
    /// Inverse solution: the stiffness or inertia that gives a mode a measured frequency.
    Tune(tune::Args),
    /// Model updating: stiffnesses, inertias and damping adjusted to measured modes,
    /// with posterior σ and what the data cannot see; writes the updated spec.
    Update(update::Args),
    /// Frequency response between a torque at one joint and a joint's motion or a
    /// spring's torque.
    Frf(frf::Args),
    /// Where to put flight sensors: predicted torque-recovery error of an accelerometer
    /// at every joint and a strain gauge on every spring, nodal points, best sets.
    Sensors(sensors::Args),
    /// Exact modal transient response to torque histories (CSV or built-in shapes).
    Simulate(simulate::Args),
    /// Summary of a flight record (MCAP, WAV, CSV) and, with a spec, joint angular acceleration.
    Replay(replay::Args),
    /// Recover the BECO torque from a record by regularized FFT deconvolution.
    Deconvolve(deconvolve::Args),
    /// A synthetic BECO flight record (MCAP, CSV or WAV) with its truth.
    Synth(synth::Args),
    /// Modes of records' free response (ERA with a stabilization check, refined by
    /// maximum likelihood), paired with the model's, per record and pooled.
    Identify(identify::Args),
    /// The main job: flight records → recovered BECO torques → target field-joint
    /// transients → SRS envelope and test specification → synthesized test transient.
    Qualify(qualify::Args),
    /// Shock response spectra of base-acceleration records (CSV).
    Srs(srs::Args),
    /// Many records in parallel: recovered torque, SRS and target response per record,
    /// a summary; resumable, shardable (`--shard K/N`, `--merge`).
    Batch(batch::Args),
    /// Stage 1 of a test spec: the envelope over flights of SRS tables (max, P95/50 or any
    /// normal tolerance limit on log₁₀ SRS) plus a margin.
    Envelope(stages::EnvelopeCommand),
    /// Stage 2: the straight-line log-log specification over an envelope (breakpoints
    /// and slopes), across the whole band asked for.
    Spec(stages::SpecCommand),
    /// Stage 3: a test transient (wavelets or damped sines) whose SRS meets a spec given
    /// as breakpoints, at rest at both ends, checked against shaker limits.
    Transient(stages::TransientCommand),
}

/// The resolution of PNG figures, for every command that draws.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct Resolution {
    /// PNG resolution, dots per inch: figures are laid out at 96 px per inch, so a
    /// full-width figure is 1750 px wide at the default (SVG figures are vector).
    #[arg(long, value_name = "DPI", default_value_t = FigureFile::DEFAULT_DPI,
          value_parser = clap::value_parser!(u32).range(
              *FigureFile::DPI_RANGE.start() as i64..=*FigureFile::DPI_RANGE.end() as i64))]
    pub dpi: u32,
}

impl Resolution {
    /// The figure at `path` (its format by extension) at this resolution.
    pub fn figure<'a>(&self, path: &'a std::path::Path) -> FigureFile<'a> {
        FigureFile::new(path).with_dpi(self.dpi)
    }
}

/// Output formats of the reporting commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Table,
    Json,
    Csv,
}

pub use beco::error::{DataError, PartialFailure, UsageError};

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // faer's own parallelism off for its operator products (the models' matrices are
    // small; the big dense solve asks for threads itself, and beco is parallel over
    // records): every thread that multiplies matrices keeps a packing buffer of twice
    // the L3 cache size, which on a machine with a large shared L3 (480 MiB here) costs
    // ~1 GB of address space per thread and failed batches under a memory limit.
    faer::set_global_parallelism(faer::Par::Seq);
    let result = match cli.command {
        Command::Modes(args) => modes::run(args),
        Command::Derive(args) => derive::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Update(args) => update::run(args),
        Command::Frf(args) => frf::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Sensors(args) => sensors::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Deconvolve(args) => deconvolve::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Identify(args) => identify::run(args),
        Command::Srs(args) => srs::run(args),
        Command::Qualify(args) => qualify::run(args),
        Command::Batch(args) => batch::run(args),
        Command::Envelope(args) => stages::envelope(args),
        Command::Spec(args) => stages::spec(args),
        Command::Transient(args) => stages::transient(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("beco: error: {}", message(&error));
            ExitCode::from(exit_code(&error))
        }
    }
}

/// The exit code of an error: that of the first error of its chain that has a kind
/// ([`beco::error::ErrorKind`]); 1 for an internal failure (an error of no kind).
fn exit_code(error: &anyhow::Error) -> u8 {
    error
        .chain()
        .find_map(ErrorKind::of)
        .map_or(1, ErrorKind::exit_code)
}

/// The message of an error and its causes, each cause given once: a cause whose text
/// its parent already shows (`FILE: No such file or directory` over the I/O error
/// itself) is not repeated.
pub fn message(error: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in error.chain() {
        let part = cause.to_string();
        if !text.contains(&part) {
            if !text.is_empty() {
                text += ": ";
            }
            text += &part;
        }
    }
    text
}

/// Checks, before any work and before anything is printed, that every output (path,
/// what writes it) can be written: its folder exists and takes files, it is none of
/// `inputs` (by device and inode), and no two outputs are one file.
pub fn check_outputs(outputs: &[(PathBuf, String)], inputs: &[PathBuf]) -> Result<()> {
    beco::io::check_distinct(outputs)?;
    for (path, _) in outputs {
        beco::io::check_output_file(path, inputs)?;
    }
    Ok(())
}

/// Loads a spec given on the command line.
pub fn load_model(path: &PathBuf, allow_disconnected: bool) -> Result<Model> {
    Ok(Model::load(path, LoadOptions { allow_disconnected })?)
}

/// How to read records whose files do not name their channels or scale (WAV), shared
/// by `replay`, `deconvolve`, `identify` and `srs`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// WAV channel names in file order (default: the spec's sensor names, in order); for
    /// a universal file, the names of its time histories in file order (default: each
    /// one's ID line 1, or NODE:DIR).
    #[arg(long, value_delimiter = ',')]
    pub channels: Option<Vec<String>>,
    /// Full scale in g: integer-PCM WAV is scaled to it (code 2^(b−1) = full scale),
    /// and samples at or beyond it are reported as saturated.
    #[arg(long, value_name = "G")]
    pub full_scale: Option<f64>,
}

impl RecordArgs {
    /// The read options for records of `model`'s sensors (of no spec: channels named
    /// only by `--channels`).
    pub fn options(&self, model: Option<&Model>) -> Result<beco::flight::ReadOptions> {
        if let Some(fs) = self.full_scale.filter(|fs| !(fs.is_finite() && *fs > 0.0)) {
            return Err(
                UsageError(format!("--full-scale {fs}: must be a positive number of g")).into(),
            );
        }
        let mut options = model.map_or_else(
            beco::flight::ReadOptions::default,
            beco::flight::ReadOptions::for_sensors,
        );
        if let Some(names) = &self.channels {
            options.channel_names = names.iter().map(|n| n.trim().to_string()).collect();
            options.dataset_names = options.channel_names.clone();
        }
        options.full_scale_g = self.full_scale;
        Ok(options)
    }
}

/// Prints a record's problems (saturation, gaps, a truncated file...) as warnings, as
/// `replay` lists them and `batch` notes them.
pub fn warn_problems(record: &beco::flight::FlightRecord) {
    for problem in &record.problems {
        eprintln!("beco: warning: {}: {problem}", record.source);
    }
}

/// The deconvolution flags that `deconvolve`, `batch` and `qualify` share.
#[derive(Debug, clap::Args)]
pub struct DeconvolutionArgs {
    /// Where the torque acts (name or joint id).
    #[arg(long, default_value = "gimbal_block")]
    pub input: String,
    /// λ: auto (GCV), gcv, lcurve, discrepancy, wiener, or a value relative to max |H|².
    #[arg(long, default_value = "auto")]
    pub lambda: String,
    /// Band of the recovered torque, LO:HI Hz.
    #[arg(long, default_value = "0:200")]
    pub band: String,
    /// Do not check each record against the model (the modes its free response shows
    /// against the model's, the torque after the forcing against its band).
    #[arg(long)]
    pub no_model_check: bool,
}

impl DeconvolutionArgs {
    /// The recovery options, with the torque recovered from `output`'s acceleration.
    pub fn options(&self, output: &str) -> Result<beco::pipeline::RecoveryOptions> {
        let lambda = beco::signal::deconvolve::Lambda::parse(&self.lambda).ok_or_else(|| {
            UsageError(format!(
                "--lambda `{}`: auto, gcv, lcurve, discrepancy, wiener or a number",
                self.lambda
            ))
        })?;
        Ok(beco::pipeline::RecoveryOptions {
            input: self.input.clone(),
            output: output.to_string(),
            lambda,
            band_hz: parse_band(&self.band)?,
        })
    }
}

/// The SRS flags that `srs`, `batch` and `qualify` share, with one meaning and one set
/// of defaults ([`beco::shock::SrsSettings::DEFAULT`]: Q = 10, 1/12 octave, 5–200 Hz).
#[derive(Debug, clap::Args)]
pub struct SrsArgs {
    /// SRS quality factor Q = 1/(2ζ).
    #[arg(long, default_value_t = SrsSettings::DEFAULT.options.q)]
    pub q: f64,
    /// SRS frequencies per octave: f_k = fmin·2^(k/N) up to fmax, and fmax itself.
    #[arg(long, alias = "srs-octave", value_name = "N",
          default_value_t = SrsSettings::DEFAULT.per_octave)]
    pub octave: u32,
    /// Lowest SRS natural frequency, Hz.
    #[arg(long, alias = "srs-fmin", value_name = "HZ",
          default_value_t = SrsSettings::DEFAULT.fmin_hz)]
    pub fmin: f64,
    /// Highest SRS natural frequency, Hz (always one of the frequencies).
    #[arg(long, alias = "srs-fmax", value_name = "HZ",
          default_value_t = SrsSettings::DEFAULT.fmax_hz)]
    pub fmax: f64,
}

impl SrsArgs {
    /// The settings, with the filters' other options from `options`; checked (a bad Q or
    /// frequency range is the request's, before any record is read).
    pub fn settings(&self, options: beco::shock::SrsOptions) -> Result<SrsSettings> {
        let settings = SrsSettings {
            fmin_hz: self.fmin,
            fmax_hz: self.fmax,
            per_octave: self.octave,
            options: beco::shock::SrsOptions {
                q: self.q,
                ..options
            },
        };
        settings.check()?;
        Ok(settings)
    }
}

/// The Monte Carlo over model uncertainty that `deconvolve` and `qualify` share.
#[derive(Debug, clap::Args)]
pub struct MonteCarloArgs {
    /// Run N samples of the model uncertainty the spec states (its `[update]` posterior,
    /// else its `[uncertainty]`) through the chain, and report the model part of the
    /// spread beside the noise part.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub monte_carlo: usize,
    /// Seed of the Monte Carlo's draws.
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    pub mc_seed: u64,
}

/// Most Monte Carlo samples accepted (each is a full recovery).
const MONTE_CARLO_MAX: usize = 1_000_000;

impl MonteCarloArgs {
    /// The distribution of `model` to sample and the options, `None` without
    /// `--monte-carlo`; a usage error when the spec states no uncertainty.
    pub fn plan(
        &self,
        model: &Model,
    ) -> Result<
        Option<(
            beco::update::Distribution,
            beco::pipeline::monte_carlo::MonteCarloOptions,
        )>,
    > {
        if self.monte_carlo == 0 {
            return Ok(None);
        }
        if self.monte_carlo < 2 || self.monte_carlo > MONTE_CARLO_MAX {
            return Err(UsageError(format!(
                "--monte-carlo {}: give 2 to {MONTE_CARLO_MAX} samples",
                self.monte_carlo
            ))
            .into());
        }
        let modes = beco::modal::solve(model)?;
        let elastic = modes.len() - modes.rigid_count;
        let distribution = beco::update::Distribution::of_spec(model, elastic).ok_or_else(|| {
            UsageError(format!(
                "{}: --monte-carlo: the spec states no model uncertainty; give it an [uncertainty] table (see the README)",
                model.origin()
            ))
        })?;
        Ok(Some((
            distribution,
            beco::pipeline::monte_carlo::MonteCarloOptions {
                samples: self.monte_carlo,
                seed: self.mc_seed,
            },
        )))
    }
}

/// A progress line on stderr every tenth of the samples.
pub fn monte_carlo_progress(label: &str) -> impl Fn(usize, usize) + Sync + '_ {
    let last = std::sync::atomic::AtomicUsize::new(0);
    move |done, all| {
        let tenth = done * 10 / all.max(1);
        if last.fetch_max(tenth, std::sync::atomic::Ordering::Relaxed) < tenth {
            eprintln!("beco: {label}: Monte Carlo {done}/{all}");
        }
    }
}

/// Parses a frequency band `LO:HI` (Hz, 0 ≤ LO < HI).
fn parse_band(text: &str) -> Result<(f64, f64)> {
    let parsed = text.split_once(':').and_then(|(lo, hi)| {
        Some((
            lo.trim().parse::<f64>().ok()?,
            hi.trim().parse::<f64>().ok()?,
        ))
    });
    match parsed {
        Some((lo, hi)) if lo >= 0.0 && hi > lo => Ok((lo, hi)),
        _ => Err(UsageError(format!("--band `{text}`: give LO:HI in Hz, 0 ≤ LO < HI")).into()),
    }
}

/// Splits a comma-separated list of points and resolves each to a joint index.
pub fn resolve_points(model: &Model, list: &str) -> Result<Vec<usize>> {
    list.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|name| Ok(model.resolve_point(name)?))
        .collect()
}
