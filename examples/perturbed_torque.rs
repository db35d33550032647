//! The README's figure of the whole story, `docs/perturbed_torque.svg`: flight 1 of the
//! perturbed Ranger (`specs/test_vehicles/ranger_perturbed.toml`, 30 dB, as `beco synth
//! ... --flight "perturbed 1" --seed 1` makes it), its BECO torque recovered with the
//! nominal spec, with the spec updated from flights 1–4 (as `beco update --records`),
//! and the truth; beside it each recovery's error against the truth, the true model's
//! too (the noise floor).
//!
//! `cargo run --release --example perturbed_torque [OUT.svg]`

#[path = "support/perturbed.rs"]
mod perturbed;

use beco::model::{LoadOptions, Model};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::plot::{plot_time_panels, FigureFile, TimePanel, Trace};
use beco::signal::{band_limited_step, relative_dynamic_error};
use perturbed::{flight, updated, Error, DYNAMIC_BAND_HZ};
use std::path::PathBuf;

/// The part of the record drawn, s: from just before BECO (0.5 s) until the pulsation
/// has decayed.
const WINDOW_S: (f64, f64) = (0.45, 0.95);

/// Every how many samples a point is drawn (at 4000 Hz: 2000 points per second, ten a
/// cycle at the band's 200 Hz), to keep the figure small.
const STRIDE: usize = 2;

fn main() -> Result<(), Error> {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::env::args().nth(1).map_or_else(
        || PathBuf::from(root).join("docs/perturbed_torque.svg"),
        PathBuf::from,
    );
    let load = |p: &str| Model::load(format!("{root}/{p}"), LoadOptions::default());
    let nominal = load("specs/ranger_final.toml")?;
    let truth = load("specs/test_vehicles/ranger_perturbed.toml")?;
    let flights = (1..=4u64)
        .map(|seed| flight(&truth, seed, 30.0))
        .collect::<Result<Vec<_>, _>>()?;
    let update = updated(&nominal, &flights)?.update;
    let flight = &flights[0];
    let options = RecoveryOptions::default();
    let names = ["nominal model", "updated model", "true model"];
    let mut torques = Vec::new();
    let mut dt_s = 0.0;
    for (name, model) in names.iter().zip([&nominal, &update.model, &truth]) {
        let recovery = Recoverer::new(model, options.clone())?.recover(&flight.record)?;
        let error = relative_dynamic_error(
            &recovery.torque,
            &flight.torque,
            &flight.ramp,
            DYNAMIC_BAND_HZ,
            recovery.dt_s,
        );
        println!(
            "{name}: dynamic torque error {:.1} % in {}–{} Hz",
            100.0 * error,
            DYNAMIC_BAND_HZ.0,
            DYNAMIC_BAND_HZ.1
        );
        dt_s = recovery.dt_s;
        torques.push((format!("{name} ({:.0} %)", 100.0 * error), recovery.torque));
    }
    let reference = band_limited_step(&flight.torque, options.band_hz, dt_s);
    let drawn: Vec<usize> = (0..reference.len())
        .step_by(STRIDE)
        .filter(|&n| (WINDOW_S.0..=WINDOW_S.1).contains(&(n as f64 * dt_s)))
        .collect();
    let times_s: Vec<f64> = drawn.iter().map(|&n| n as f64 * dt_s).collect();
    let at = |x: &[f64]| drawn.iter().map(|&n| x[n]).collect::<Vec<f64>>();
    let truth_drawn = at(&reference);
    let recovered: Vec<(String, Vec<f64>)> =
        torques.iter().map(|(l, t)| (l.clone(), at(t))).collect();
    let errors: Vec<(String, Vec<f64>)> = recovered
        .iter()
        .map(|(l, t)| {
            (
                l.clone(),
                t.iter().zip(&truth_drawn).map(|(a, b)| a - b).collect(),
            )
        })
        .collect();
    let torque_panel = TimePanel {
        title: "BECO torque at the gimbal block, perturbed vehicle, flight 1, 30 dB".into(),
        y_label: "torque, in·lb".into(),
        traces: recovered[..2]
            .iter()
            .map(|(l, t)| Trace::new(l, &times_s, t))
            .chain([Trace::new("truth (0–200 Hz)", &times_s, &truth_drawn)])
            .collect(),
    };
    let error_panel = TimePanel {
        title: "recovered less true torque (dynamic error in 5–200 Hz)".into(),
        y_label: "torque error, in·lb".into(),
        traces: errors
            .iter()
            .map(|(l, e)| Trace::new(l, &times_s, e))
            .collect(),
    };
    plot_time_panels(FigureFile::new(&out), &[torque_panel, error_panel])?;
    println!("wrote {}", out.display());
    Ok(())
}
