//! `beco sensors SPEC`: where to put flight sensors, accelerometers and strain gauges.

use super::{load_model, DeconvolutionArgs, Format};
use anyhow::Result;
use beco::pipeline::placement::{self, Candidates, Placement, PlacementOptions};
use beco::plot::{FlownSensors, PlacementFigure, PlacementPoint};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum CandidateArg {
    /// An accelerometer pair at every joint with inertia.
    Joints,
    /// A strain-gauge bridge on every spring.
    Springs,
    All,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML).
    spec: PathBuf,
    #[command(flatten)]
    deconvolution: DeconvolutionArgs,
    /// Signal-to-noise ratio of every sensor, dB (its torsional RMS over the noise's).
    #[arg(long, default_value_t = 30.0)]
    snr_db: f64,
    /// Which places are candidates.
    #[arg(long, value_enum, default_value_t = CandidateArg::All)]
    candidates: CandidateArg,
    /// Size of the best set (greedy forward selection).
    #[arg(long, default_value_t = 3)]
    count: usize,
    /// Sample rate of the record the prediction is made for, Hz.
    #[arg(long, default_value_t = 4000.0)]
    rate: f64,
    /// Its duration, s.
    #[arg(long, default_value_t = 1.5)]
    duration: f64,
    /// Time of the cutoff from its start, s.
    #[arg(long, default_value_t = 0.5)]
    onset: f64,
    /// Vehicles drawn from the spec's [uncertainty] (its [update] posterior where it has
    /// one): the spread and worst case of each predicted error, recovered with the
    /// spec's model, and the nodal points' shifts per 1σ of each parameter.
    #[arg(long, default_value_t = 0)]
    monte_carlo: usize,
    /// Seed of the BECO torque and of the Monte Carlo draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Plot the predicted error along the station axis (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Accept a model that falls apart into several parts.
    #[arg(long)]
    allow_disconnected: bool,
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, args.allow_disconnected)?;
    let recovery = args.deconvolution.options("all")?;
    let options = PlacementOptions {
        input: recovery.input,
        band_hz: recovery.band_hz,
        snr_db: args.snr_db,
        candidates: match args.candidates {
            CandidateArg::Joints => Candidates::Joints,
            CandidateArg::Springs => Candidates::Springs,
            CandidateArg::All => Candidates::All,
        },
        count: args.count,
        sample_rate_hz: args.rate,
        duration_s: args.duration,
        onset_s: args.onset,
        seed: args.seed,
        monte_carlo: args.monte_carlo,
        lambda: recovery.lambda,
    };
    let study = placement::study(&model, &options)?;
    let text = match args.format {
        Format::Table => table(&study),
        Format::Json => serde_json::to_string_pretty(&to_json(&study))? + "\n",
        Format::Csv => csv(&study),
    };
    print!("{text}");
    for warning in &study.warnings {
        eprintln!("beco: warning: {}: {warning}", args.spec.display());
    }
    if let Some(path) = &args.plot {
        beco::plot::plot_placement(&figure(&study, model.name()), path)?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// The placement figure of a study.
fn figure<'a>(study: &Placement, title: &'a str) -> PlacementFigure<'a> {
    let points = |kind: &str| -> Vec<PlacementPoint> {
        study
            .candidates
            .iter()
            .filter(|c| c.place.kind() == kind)
            .map(|c| PlacementPoint {
                station: c.station,
                branch: c.branch,
                error: c.predicted_error,
                spread: c.robustness.map(|r| (r.p5, r.p95)),
            })
            .collect()
    };
    PlacementFigure {
        title,
        station_label: format!("station, {}", study.station_unit),
        accelerometers: points("accelerometer"),
        strain_gauges: points("strain"),
        nodes: study
            .modes
            .iter()
            .flat_map(|m| m.nodes.iter().map(move |&s| (m.number, s)))
            .collect(),
        flown: study.flown.as_ref().map(|f| FlownSensors {
            label: format!("the spec's sensors ({})", f.sensors.join(", ")),
            stations: f.stations.clone(),
            error: f.predicted_error,
        }),
    }
}

fn set_label(study: &Placement, members: &[usize]) -> String {
    members
        .iter()
        .map(|&i| study.candidates[i].place.label())
        .collect::<Vec<_>>()
        .join(" + ")
}

fn table(study: &Placement) -> String {
    let o = &study.options;
    let unit = study.station_unit;
    let mut text = format!(
        "Predicted band-L2 error of the torque recovered at {} ({}–{} Hz, SNR {} dB, λ {}, record {} s at {} Hz, onset {} s)\n",
        o.input, o.band_hz.0, o.band_hz.1, o.snr_db, o.lambda.name(), o.duration_s, o.sample_rate_hz, o.onset_s
    );
    let _ = writeln!(
        text,
        "\nIn-band elastic modes and their nodal points (station, {unit}):"
    );
    for m in &study.modes {
        let nodes: Vec<String> = m.nodes.iter().map(|s| format!("{s:.1}")).collect();
        let _ = writeln!(
            text,
            "  mode {:>2}  {:>7.2} Hz  nodes: {}",
            m.number,
            m.frequency_hz,
            if nodes.is_empty() {
                "none".into()
            } else {
                nodes.join(", ")
            }
        );
    }
    let monte_carlo = study.options.monte_carlo > 0;
    if monte_carlo {
        let _ = writeln!(
            text,
            "\nNodal-point shift for +1σ of each uncertain parameter ({} vehicles drawn), {unit}:",
            study.options.monte_carlo
        );
        for m in &study.modes {
            for shift in &m.node_shifts {
                let values: Vec<String> = shift
                    .shift_per_sigma
                    .iter()
                    .map(|v| v.map_or("-".into(), |v| format!("{v:+.1}")))
                    .collect();
                if !values.is_empty() {
                    let _ = writeln!(
                        text,
                        "  mode {:>2} {:<10} {}",
                        m.number,
                        shift.parameter,
                        values.join(", ")
                    );
                }
            }
        }
    }
    let _ = write!(
        text,
        "\n{:<12} {:>9} {:>9} {:>8} {:>8}",
        "sensor", "station", "error", "bias", "noise"
    );
    if monte_carlo {
        let _ = write!(text, " {:>8} {:>8} {:>8}", "MC P50", "MC P95", "MC max");
    }
    for m in &study.modes {
        let _ = write!(text, " {:>13}", format!("m{} amp|node", m.number));
    }
    text.push('\n');
    for c in &study.candidates {
        let _ = write!(
            text,
            "{:<12} {:>9.1} {:>8.2}% {:>7.2}% {:>7.2}%",
            c.place.label(),
            c.station,
            100.0 * c.predicted_error,
            100.0 * c.bias_error,
            100.0 * c.noise_error
        );
        if let Some(r) = c.robustness {
            let _ = write!(
                text,
                " {:>7.2}% {:>7.2}% {:>7.2}%",
                100.0 * r.median,
                100.0 * r.p95,
                100.0 * r.worst
            );
        }
        for (a, d) in c.modal_amplitude.iter().zip(&c.node_distance) {
            let distance = d.map_or("-".into(), |d| format!("{d:.0}"));
            let _ = write!(text, " {:>13}", format!("{a:.2e}|{distance}"));
        }
        text.push('\n');
    }
    let best = &study.candidates[study.best_single];
    let _ = writeln!(
        text,
        "\nBest single sensor: {} (station {:.1} {unit}), {:.2}%",
        best.place.label(),
        best.station,
        100.0 * best.predicted_error
    );
    if let Some(pair) = &study.best_pair {
        let _ = writeln!(
            text,
            "Best pair: {}, {:.2}%",
            set_label(study, &pair.members),
            100.0 * pair.predicted_error
        );
    }
    let _ = writeln!(
        text,
        "Best set of {}: {}, {:.2}%",
        study.best_set.members.len(),
        set_label(study, &study.best_set.members),
        100.0 * study.best_set.predicted_error
    );
    if let Some(flown) = &study.flown {
        let ratio = flown.predicted_error / best.predicted_error;
        let stations: Vec<String> = flown.stations.iter().map(|s| format!("{s:.1}")).collect();
        let _ = writeln!(
            text,
            "The spec's sensors ({}, station {} {unit}): {:.2}%, {:.2}× the best single sensor's, {:.1} {unit} from it",
            flown.sensors.join(", "),
            stations.join(", "),
            100.0 * flown.predicted_error,
            ratio,
            flown
                .stations
                .iter()
                .map(|s| (s - best.station).abs())
                .fold(f64::INFINITY, f64::min)
        );
    }
    if let Some(floor) = &study.model_floor {
        let _ = writeln!(
            text,
            "With the model uncertain ({} vehicles from the spec's [uncertainty]): {} {:.2}% median, {:.2}% P95, {:.2}% worst, against {:.2}% nominal",
            floor.vehicles,
            floor.place.label(),
            100.0 * floor.spread.median,
            100.0 * floor.spread.p95,
            100.0 * floor.spread.worst,
            100.0 * floor.nominal
        );
    }
    let _ = writeln!(text, "Method: {}.", study.method);
    text
}

fn to_json(study: &Placement) -> serde_json::Value {
    let mut value = serde_json::to_value(study).unwrap_or_default();
    value["options"]["lambda"] = json!(study.options.lambda.name());
    value["best_single_label"] = json!(study.candidates[study.best_single].place.label());
    if let Some(pair) = &study.best_pair {
        value["best_pair_label"] = json!(set_label(study, &pair.members));
    }
    value["best_set_label"] = json!(set_label(study, &study.best_set.members));
    value
}

fn csv(study: &Placement) -> String {
    let mut text =
        String::from("kind,place,station,predicted_error,bias_error,noise_error,lambda_relative");
    for m in &study.modes {
        let _ = write!(text, ",mode{0}_amplitude,mode{0}_node_distance", m.number);
    }
    text.push_str(",mc_p5,mc_median,mc_p95,mc_worst\n");
    for c in &study.candidates {
        let place = match c.place {
            placement::Place::Accelerometer { joint } => joint.to_string(),
            placement::Place::Strain { spring: [a, b] } => format!("{a}-{b}"),
        };
        let _ = write!(
            text,
            "{},{},{},{:e},{:e},{:e},{:e}",
            c.place.kind(),
            place,
            c.station,
            c.predicted_error,
            c.bias_error,
            c.noise_error,
            c.lambda_relative
        );
        for (a, d) in c.modal_amplitude.iter().zip(&c.node_distance) {
            let _ = write!(
                text,
                ",{a:e},{}",
                d.map_or(String::new(), |d| d.to_string())
            );
        }
        match c.robustness {
            Some(r) => {
                let _ = write!(text, ",{:e},{:e},{:e},{:e}", r.p5, r.median, r.p95, r.worst);
            }
            None => text.push_str(",,,,"),
        }
        text.push('\n');
    }
    text
}
