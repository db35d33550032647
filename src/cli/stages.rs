//! `beco envelope`, `beco spec`, `beco transient`: the qualification stages on data from
//! anywhere (CSV in the columns `qualify` writes, or universal files), and the flags
//! `qualify` shares with them.

use super::UsageError;
use anyhow::Result;
use beco::pipeline::stages::{self, LevelUnit, SpectrumTable, TransientFiles};
use beco::plot::{plot_spec, PlotFormat, SpecPlot};
use beco::schema;
use beco::shock::Envelope;
use beco::shock::{
    band_of, smooth, smooth_through, Basis, EnvelopeKind, LimitCheck, LogLogLine, ShakerLimits,
    SmoothingOptions, Specification, Synthesis, SynthesisOptions,
};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The envelope flags (`envelope`, `qualify`).
#[derive(Debug, clap::Args)]
pub struct EnvelopeArgs {
    /// Envelope over flights: max, p95-50, p99-90, or any pβ/γ (normal tolerance limit
    /// on log₁₀ SRS: β % coverage at γ % confidence, the values taken as lognormal).
    #[arg(long = "method", visible_alias = "envelope", default_value = "p95-50")]
    pub method: String,
    /// Margin over the envelope, dB.
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    pub margin_db: f64,
}

impl EnvelopeArgs {
    pub fn kind(&self) -> Result<EnvelopeKind> {
        EnvelopeKind::parse(&self.method).ok_or_else(|| {
            UsageError(format!(
                "--method `{}`: max, p95-50, p99-90 or pβ/γ with β and γ in percent (p97.5/50)",
                self.method
            ))
            .into()
        })
    }
}

/// The transient flags (`transient`, `qualify`).
#[derive(Debug, clap::Args)]
pub struct TransientArgs {
    /// Tolerance band of the test transient's SRS about the specification, LO:HI dB.
    #[arg(long, default_value = "-1.5:3", allow_hyphen_values = true)]
    pub tolerance: String,
    /// Sample rate of the test transient, Hz [default: the roundest rate of at least 20
    /// samples per cycle of the highest frequency, from 1, 2, 2.5, 4, 5, 8 × 10ᵏ].
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Length of the test transient, s [default: three half-sines of the lowest frequency;
    /// for damped sines, until the lowest one has decayed to 10⁻³].
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Components of the test transient: wavelets (each at rest at both ends) or damped
    /// sines (the drift correction brings them to rest).
    #[arg(long, value_enum, default_value_t = BasisArg::Wavelets)]
    pub basis: BasisArg,
    /// Least damping ratio of damped sines.
    #[arg(long, default_value_t = 0.05)]
    pub zeta: f64,
    /// Seed of the test transient's delays and signs.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Shaker limit on the test transient's acceleration (the spec's unit: rad/s²).
    #[arg(long, value_name = "A")]
    pub shaker_accel: Option<f64>,
    /// Shaker limit on velocity (the spec's unit × s: rad/s).
    #[arg(long, value_name = "V")]
    pub shaker_velocity: Option<f64>,
    /// Shaker limit on displacement (the spec's unit × s²: rad).
    #[arg(long, value_name = "D")]
    pub shaker_displacement: Option<f64>,
    /// Write the results and exit 0 even when a shaker limit or the tolerance band is
    /// exceeded (otherwise an error, exit 3, after the files are written).
    #[arg(long)]
    pub allow_exceed: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BasisArg {
    Wavelets,
    DampedSines,
}

impl TransientArgs {
    pub fn synthesis(&self, q: f64) -> Result<SynthesisOptions> {
        let (low, high) = parse_tolerance(&self.tolerance)?;
        Ok(SynthesisOptions {
            q,
            tolerance_low_db: low,
            tolerance_high_db: high,
            seed: self.seed,
            sample_rate_hz: self.rate,
            duration_s: self.duration,
            basis: match self.basis {
                BasisArg::Wavelets => Basis::Wavelets,
                BasisArg::DampedSines => Basis::DampedSines { zeta: self.zeta },
            },
            ..SynthesisOptions::default()
        })
    }

    pub fn shaker(&self) -> Result<ShakerLimits> {
        for (flag, value) in [
            ("--shaker-accel", self.shaker_accel),
            ("--shaker-velocity", self.shaker_velocity),
            ("--shaker-displacement", self.shaker_displacement),
        ] {
            if let Some(v) = value.filter(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(UsageError(format!("{flag} {v}: a positive limit")).into());
            }
        }
        Ok(ShakerLimits {
            accel: self.shaker_accel,
            velocity: self.shaker_velocity,
            displacement: self.shaker_displacement,
        })
    }

    /// The options as `name = value` rows, limits in `unit`'s display units.
    pub fn options_table(&self, unit: &LevelUnit) -> Vec<(String, String)> {
        let integral = |k: usize| unit.integral(k).map_or("", |(_, d)| d);
        let optional =
            |v: Option<f64>, u: &str| v.map_or("none".to_string(), |v| format!("{v} {u}"));
        vec![
            ("tolerance_db".into(), self.tolerance.clone()),
            (
                "rate_hz".into(),
                self.rate.map_or("round default".into(), |r| r.to_string()),
            ),
            (
                "duration_s".into(),
                self.duration.map_or("default".into(), |d| d.to_string()),
            ),
            (
                "basis".into(),
                match self.basis {
                    BasisArg::Wavelets => "wavelets".into(),
                    BasisArg::DampedSines => format!("damped sines, ζ ≥ {}", self.zeta),
                },
            ),
            ("seed".into(), self.seed.to_string()),
            (
                "shaker_accel".into(),
                optional(self.shaker_accel, unit.display()),
            ),
            (
                "shaker_velocity".into(),
                optional(self.shaker_velocity, integral(0)),
            ),
            (
                "shaker_displacement".into(),
                optional(self.shaker_displacement, integral(1)),
            ),
        ]
    }

    /// The error to end with when the transient exceeds a limit or misses the band,
    /// unless `--allow-exceed`; each is printed.
    pub fn verdict(&self, transient: &Synthesis, limits: &[LimitCheck]) -> Result<()> {
        let mut problems = Vec::new();
        for l in limits.iter().filter(|l| !l.pass) {
            problems.push(format!(
                "peak {} {:.4e} exceeds the shaker limit {:.4e}",
                l.quantity, l.peak, l.limit
            ));
        }
        if !transient.within_band {
            let (low, high) = transient.error_range_db();
            problems.push(format!(
                "its SRS lies {low:+.2}..{high:+.2} dB of the spec, outside the tolerance {:+.1}/{:+.1} dB",
                transient.tolerance_low_db, transient.tolerance_high_db
            ));
        }
        if problems.is_empty() {
            return Ok(());
        }
        let text = format!("test transient: {}", problems.join("; "));
        if self.allow_exceed {
            eprintln!("beco: warning: {text} (allowed by --allow-exceed)");
            Ok(())
        } else {
            Err(super::DataError(format!("{text}; pass --allow-exceed to accept it")).into())
        }
    }
}

pub fn parse_tolerance(text: &str) -> Result<(f64, f64)> {
    let parsed = text.split_once(':').and_then(|(lo, hi)| {
        Some((
            lo.trim().parse::<f64>().ok()?,
            hi.trim().parse::<f64>().ok()?,
        ))
    });
    match parsed {
        Some((lo, hi)) if lo < 0.0 && hi > 0.0 => Ok((lo, hi)),
        _ => Err(UsageError(format!(
            "--tolerance `{text}`: give LO:HI in dB with LO < 0 < HI, e.g. -1.5:3"
        ))
        .into()),
    }
}

/// Prints the breakpoints and slopes of a spec.
pub fn breakpoints_text(line: &LogLogLine, unit: &LevelUnit) -> String {
    let mut text = format!(
        "{:>14} {:>16} {:>22}\n",
        "frequency_hz",
        unit.column("level"),
        "slope_db_per_octave"
    );
    let slopes = line.slopes_db_per_octave();
    for (i, b) in line.breakpoints.iter().enumerate() {
        let slope = slopes.get(i).map_or(String::new(), |s| format!("{s:+.2}"));
        let _ = writeln!(
            text,
            "{:>14.2} {:>16.6e} {slope:>22}",
            b.frequency_hz, b.level
        );
    }
    text
}

// ---------------------------------------------------------------------------------------

/// `beco envelope SRS... [--method] [--margin-db]`.
#[derive(Debug, clap::Args)]
pub struct EnvelopeCommand {
    /// SRS tables (CSV: `frequency_hz`, then `srs_NAME_UNIT` per flight, as `qualify`'s
    /// srs.csv and `beco srs --format csv`) or universal files (.uff, type-24 spectra),
    /// all at the same frequencies.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[command(flatten)]
    envelope: EnvelopeArgs,
    /// Write the envelope table here (CSV: `frequency_hz`, the flights, `maximum_UNIT`,
    /// `envelope_UNIT`, `level_UNIT`; .uff: the same as shock response spectra).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

pub fn envelope(args: EnvelopeCommand) -> Result<()> {
    let kind = args.envelope.kind()?;
    let mut table = stages::read_spectrum_tables(&args.inputs)?;
    sort_flights(&mut table);
    let envelope = Envelope::new(
        &table.frequency_hz,
        &table.spectra,
        kind,
        args.envelope.margin_db,
    )?;
    let mut head = format!(
        "envelope: {} of {} flight(s) ({}), {:+.1} dB margin, {} frequencies from {} to {} Hz",
        kind.describe(),
        envelope.flights,
        table.names.join(", "),
        envelope.margin_db,
        table.frequency_hz.len(),
        table.frequency_hz[0],
        table.frequency_hz[table.frequency_hz.len() - 1],
    );
    if let Some(k) = envelope.tolerance_factor {
        let _ = write!(
            head,
            "\ntolerance factor k = {k:.4} (exact non-central t) for n = {}",
            envelope.flights
        );
    }
    println!("{head}");
    println!(
        "{:>14} {:>16} {:>16} {:>16}",
        "frequency_hz",
        table.unit.column("maximum"),
        table.unit.column("envelope"),
        table.unit.column("level")
    );
    for k in 0..envelope.frequency_hz.len() {
        println!(
            "{:>14.4} {:>16.6e} {:>16.6e} {:>16.6e}",
            envelope.frequency_hz[k], envelope.maximum[k], envelope.envelope[k], envelope.level[k]
        );
    }
    if let Some(out) = &args.out {
        write_envelope(out, &table, &envelope)?;
        eprintln!("beco: wrote {}", out.display());
    }
    Ok(())
}

/// Flights in flight order (Ranger VI before Ranger IX).
fn sort_flights(table: &mut SpectrumTable) {
    let mut order: Vec<usize> = (0..table.names.len()).collect();
    order.sort_by_key(|&i| stages::flight_order_key(&table.names[i]));
    table.names = order.iter().map(|&i| table.names[i].clone()).collect();
    table.spectra = order.iter().map(|&i| table.spectra[i].clone()).collect();
}

fn write_envelope(out: &Path, table: &SpectrumTable, envelope: &Envelope) -> Result<()> {
    match beco::flight::RecordFormat::from_path(out) {
        Some(beco::flight::RecordFormat::Csv) => {
            stages::write_envelope_table(out, table, envelope)?
        }
        Some(beco::flight::RecordFormat::Uff) => {
            let unit = &table.unit;
            let mut columns: Vec<(String, &[f64])> = table
                .names
                .iter()
                .zip(&table.spectra)
                .map(|(n, s)| (unit.column(&schema::spectrum(n)), s.as_slice()))
                .collect();
            columns.push((unit.column("maximum"), &envelope.maximum));
            columns.push((unit.column("envelope"), &envelope.envelope));
            columns.push((unit.column("level"), &envelope.level));
            let functions =
                stages::spectrum_functions(&envelope.frequency_hz, &columns, unit, 0, f64::NAN);
            beco::flight::uff::write_uff(out, &functions, beco::flight::uff::Encoding::Ascii)?;
        }
        _ => {
            return Err(UsageError(format!(
                "--out {}: expected FILE.csv or FILE.uff",
                out.display()
            ))
            .into())
        }
    }
    Ok(())
}

/// `beco spec ENVELOPE.csv [--segments N | --breakpoints F,...] [--fmin] [--fmax]`.
#[derive(Debug, clap::Args)]
pub struct SpecCommand {
    /// Envelope table (CSV: `frequency_hz` and `level_UNIT`, the envelope with its margin,
    /// as `beco envelope --out` and `qualify`'s envelope.csv write it).
    input: PathBuf,
    /// Most straight-line segments (the least-excess line of at most N segments).
    #[arg(long, default_value_t = 6, conflicts_with = "breakpoints")]
    segments: usize,
    /// Breakpoint frequencies of the spec, Hz (inside the band; the band's ends are
    /// breakpoints too); the levels are chosen to cover the envelope with least excess.
    #[arg(long, value_name = "F1,F2,...", value_delimiter = ',')]
    breakpoints: Option<Vec<f64>>,
    /// Lowest frequency of the spec, Hz [default: the envelope's first].
    #[arg(long, value_name = "HZ")]
    fmin: Option<f64>,
    /// Highest frequency of the spec, Hz [default: the envelope's last].
    #[arg(long, value_name = "HZ")]
    fmax: Option<f64>,
    /// Write the breakpoint table here (CSV: `frequency_hz`, `level_UNIT`,
    /// `slope_db_per_octave`).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Plot the envelope and the spec (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    resolution: super::Resolution,
}

pub fn spec(args: SpecCommand) -> Result<()> {
    let (frequency_hz, level, unit) = stages::read_envelope_level(&args.input)?;
    let (first, last) = (frequency_hz[0], frequency_hz[frequency_hz.len() - 1]);
    let fmin = args.fmin.unwrap_or(first);
    let fmax = args.fmax.unwrap_or(last);
    if !(fmin > 0.0 && fmax > fmin && fmin.is_finite() && fmax.is_finite()) {
        return Err(UsageError(format!("--fmin {fmin} --fmax {fmax}: 0 < fmin < fmax")).into());
    }
    let (band_f, band_l) = band_of(&frequency_hz, &level, fmin, fmax).ok_or_else(|| {
        UsageError(format!(
            "--fmin {fmin} --fmax {fmax}: the envelope covers {first} to {last} Hz"
        ))
    })?;
    let smoothing = SmoothingOptions {
        max_segments: args.segments,
        ..SmoothingOptions::default()
    };
    let line = match &args.breakpoints {
        None => smooth(&band_f, &band_l, &smoothing)?,
        Some(inner) => {
            let mut knots = vec![band_f[0]];
            knots.extend(
                inner
                    .iter()
                    .copied()
                    .filter(|f| *f > band_f[0] && *f < band_f[band_f.len() - 1]),
            );
            if let Some(outside) = inner
                .iter()
                .find(|f| !(**f > band_f[0] && **f < band_f[band_f.len() - 1]))
            {
                return Err(UsageError(format!(
                    "--breakpoints: {outside} Hz is not inside the band {} to {} Hz",
                    band_f[0],
                    band_f[band_f.len() - 1]
                ))
                .into());
            }
            knots.push(band_f[band_f.len() - 1]);
            smooth_through(&band_f, &band_l, &knots, &smoothing)?
        }
    };
    if fmin < first || fmax > last {
        eprintln!(
            "beco: warning: the envelope covers {first} to {last} Hz; the spec's end segments are extended to {fmin} to {fmax} Hz"
        );
    }
    let line = line.extended_to(fmin, fmax);
    println!(
        "spec: {} breakpoints from {} to {} Hz over {} ({}), excess {:.2} dB·decade",
        line.breakpoints.len(),
        fmin,
        fmax,
        args.input.display(),
        unit.column("level"),
        line.excess_db_decade
    );
    print!("{}", breakpoints_text(&line, &unit));
    if let Some(out) = &args.out {
        stages::write_breakpoints(out, &line, &unit)?;
        eprintln!("beco: wrote {}", out.display());
    }
    if let Some(path) = &args.plot {
        let envelope = Envelope::new(
            &frequency_hz,
            std::slice::from_ref(&level),
            EnvelopeKind::Maximum,
            0.0,
        )?;
        let spec = Specification::from_envelope(envelope, line);
        let plot = SpecPlot {
            flights: &[],
            band_db: (0.0, 0.0),
            synthesized: None,
            y_label: &format!("SRS, {}", unit.display()),
        };
        plot_spec(&spec, &plot, args.resolution.figure(path))?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// `beco transient SPEC.csv [--tolerance] [--rate] [--duration] [--shaker-*]`.
#[derive(Debug, clap::Args)]
pub struct TransientCommand {
    /// Specification as breakpoints (CSV: `frequency_hz`, `level_UNIT`, as `beco spec
    /// --out` and `qualify`'s breakpoints.csv write it, or typed in by hand).
    input: PathBuf,
    #[command(flatten)]
    transient: TransientArgs,
    /// SRS quality factor of the spec.
    #[arg(long, default_value_t = 10.0)]
    q: f64,
    /// Synthesis frequencies per octave across the spec's band.
    #[arg(long, default_value_t = 12)]
    octave: u32,
    /// Output folder: transient.csv, .mcap, .uff, the plot, transient_srs.csv.
    #[arg(long, default_value = "runs/transient")]
    out: PathBuf,
    /// Figures: svg, png, or none (a headless run draws nothing).
    #[arg(long, default_value = "svg")]
    plots: PlotFormat,
    #[command(flatten)]
    resolution: super::Resolution,
    /// Write the universal file as binary 58b rather than ASCII 58.
    #[arg(long)]
    binary_uff: bool,
    /// Response node of the universal file (the joint the shaker drives).
    #[arg(long, default_value_t = 16)]
    node: i64,
}

pub fn transient(args: TransientCommand) -> Result<()> {
    let (line, unit) = stages::read_breakpoints(&args.input)?;
    let options = args.transient.synthesis(args.q)?;
    let shaker = args.transient.shaker()?;
    let transient = stages::test_transient(&line, args.octave, &options)?;
    let limits = transient.check_limits(&shaker);
    beco::io::create_dir_all(&args.out)?;
    let files = TransientFiles {
        unit: unit.clone(),
        plots: args.plots.with_dpi(args.resolution.dpi),
        binary_uff: args.binary_uff,
        node: args.node,
        name: "test transient",
    };
    let mut written = stages::write_transient_files(&args.out, &transient, &files)?;
    let srs = args.out.join("transient_srs.csv");
    write_transient_srs(&srs, &transient, &unit)?;
    written.push(srs);
    print!("{}", transient_summary(&transient, &limits, &unit));
    eprintln!(
        "beco: wrote {} files to {}",
        written.len(),
        args.out.display()
    );
    args.transient.verdict(&transient, &limits)
}

/// The transient's SRS against the spec and its band.
fn write_transient_srs(path: &Path, transient: &Synthesis, unit: &LevelUnit) -> Result<()> {
    let band = |db: f64| -> Vec<f64> {
        transient
            .spec
            .iter()
            .map(|v| v * 10f64.powf(db / 20.0))
            .collect()
    };
    let (low, high) = (
        band(transient.tolerance_low_db),
        band(transient.tolerance_high_db),
    );
    let mut text = format!(
        "frequency_hz,{},{},{},{},error_db\n",
        unit.column("spec"),
        unit.column("spec_low"),
        unit.column("spec_high"),
        unit.column("transient_srs")
    );
    for k in 0..transient.frequency_hz.len() {
        let _ = writeln!(
            text,
            "{:?},{:?},{:?},{:?},{:?},{:?}",
            transient.frequency_hz[k],
            transient.spec[k],
            low[k],
            high[k],
            transient.srs[k],
            transient.error_db[k]
        );
    }
    beco::io::write_bytes(path, text.as_bytes())?;
    Ok(())
}

/// What `transient` prints: the transient, its SRS against the spec, its peaks.
pub fn transient_summary(transient: &Synthesis, limits: &[LimitCheck], unit: &LevelUnit) -> String {
    let (low, high) = transient.error_range_db();
    let kind = if transient.wavelets.iter().any(|w| w.zeta.is_some()) {
        "damped sines"
    } else {
        "wavelets"
    };
    let mut text = format!(
        "test transient: {} {kind}, {} samples at {} Hz ({:.4} s); SRS {low:+.2}..{high:+.2} dB of the spec (tolerance {:+.1}/{:+.1} dB): {}\n",
        transient.wavelets.len(),
        transient.accel.len(),
        1.0 / transient.dt_s,
        transient.dt_s * (transient.accel.len() - 1) as f64,
        transient.tolerance_low_db,
        transient.tolerance_high_db,
        if transient.within_band { "within" } else { "NOT within" },
    );
    let _ = writeln!(
        text,
        "final velocity {:.2e}, final displacement {:.2e} (zero by construction)",
        transient.velocity.last().copied().unwrap_or(0.0),
        transient.displacement.last().copied().unwrap_or(0.0)
    );
    let integral = |k: usize| unit.integral(k).map_or("", |(_, d)| d).to_string();
    let units = [unit.display().to_string(), integral(0), integral(1)];
    for ((quantity, peak), u) in [
        ("acceleration", transient.peak_accel),
        ("velocity", transient.peak_velocity),
        ("displacement", transient.peak_displacement),
    ]
    .into_iter()
    .zip(&units)
    {
        let limit = limits
            .iter()
            .find(|l| l.quantity == quantity)
            .map_or(String::new(), |l| {
                format!(
                    "  limit {:.4e} {u}: {}",
                    l.limit,
                    if l.pass { "pass" } else { "EXCEEDED" }
                )
            });
        let _ = writeln!(text, "peak {quantity:<12} {peak:.4e} {u}{limit}");
    }
    text
}
