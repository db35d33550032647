//! The memorandum's point, shown: on one synthetic Ranger VI record (seed 6, 40 dB),
//! the time-domain deconvolution (forward substitution in the lower-triangular
//! convolution system, the recursive inverse filter) diverges, while the regularized
//! frequency-domain solution of the shipped pipeline stays bounded and close to the
//! truth. Writes `docs/deconvolution_divergence.svg`:
//!
//! `cargo run --release --example deconvolution_divergence [OUT.svg]`

use beco::flight::{convert, read_record, ReadOptions};
use beco::modal;
use beco::model::{JointId, LoadOptions, Model};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::response::{Frf, Output};
use beco::signal::deconvolve::{time_domain_inverse, DeconvolutionPlan};
use beco::signal::RealFft;
use beco::synth::{self, SynthOptions};
use plotters::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| format!("{root}/docs/deconvolution_divergence.svg"));
    let model = Model::load(
        format!("{root}/specs/ranger_final.toml"),
        LoadOptions::default(),
    )?;
    let options = SynthOptions {
        flight: "Ranger VI".into(),
        seed: 6,
        snr_db: 40.0,
        ..SynthOptions::default()
    };
    let synthetic = synth::synthesize(&model, &options)?;
    let path = std::env::temp_dir().join(format!("beco-divergence-{}.mcap", std::process::id()));
    let flight = synth::metadata(&options, &synthetic, "examples/deconvolution_divergence");
    synth::write_mcap(&path, &model, &synthetic, &flight, true)?;
    let record = read_record(&path, &ReadOptions::default())?;
    let _ = std::fs::remove_file(&path);

    // Frequency domain: the shipped pipeline.
    let recovery = Recoverer::new(&model, RecoveryOptions::default())?.recover(&record)?;

    // Time domain: the same record (bias removed), the model's discrete impulse
    // response from the gimbal block to θ̈43 on the same grid.
    let theta = convert::joint_acceleration(&record, &model, JointId::new(43))?;
    let measured: Vec<f64> = theta
        .accel_rad_s2
        .iter()
        .map(|v| v - recovery.primary().bias)
        .collect();
    let modes = modal::solve(&model)?;
    let frf = Frf::new(
        &model,
        &modes,
        model.resolve_point("gimbal_block")?,
        Output::Acceleration(model.resolve_point("adapter_accelerometers")?),
        model.damping(),
    )?;
    let plan = DeconvolutionPlan::new(
        recovery.padded_len,
        synthetic.dt_s,
        |f| frf.eval(f),
        (0.0, 2000.0),
    )?;
    let impulse = RealFft::new(plan.len()).inverse(plan.transfer());
    let time_domain = time_domain_inverse(&impulse[..measured.len()], &measured);

    let truth = &synthetic.truth_torque;
    let t: Vec<f64> = (0..truth.len())
        .map(|n| n as f64 * synthetic.dt_s)
        .collect();
    let peak = |x: &[f64]| x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let first_blowup = time_domain
        .iter()
        .position(|v| !v.is_finite() || v.abs() > 10.0 * peak(truth));
    println!(
        "truth peak {:.0} in·lb; frequency domain peak {:.0} in·lb (λ {:.2e}, ±1σ {:.0}); time domain peak {:e} in·lb, beyond 10× the truth from {}",
        peak(truth),
        recovery.torque_peak(),
        recovery.deconvolution.lambda_relative,
        recovery.deconvolution.forcing_std,
        peak(&time_domain),
        first_blowup.map_or("never".into(), |n| format!("{:.4} s", t[n])),
    );

    let root_area = SVGBackend::new(&out, (1120, 420)).into_drawing_area();
    root_area.fill(&WHITE)?;
    let (left, right) = root_area.split_horizontally(560);
    // Left: |T| on a log scale, both methods and the truth.
    let log = |v: f64| v.abs().max(1.0).log10();
    let y_top = time_domain
        .iter()
        .filter(|v| v.is_finite())
        .map(|v| log(*v))
        .fold(5.0f64, f64::max)
        .min(300.0);
    let mut chart = ChartBuilder::on(&left)
        .caption("|torque at joint 41|, log10 in·lb", ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t[t.len() - 1], 0.0..y_top + 1.0)?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc("log10 |T|")
        .draw()?;
    let series: [(&[f64], RGBColor, &str); 3] = [
        (
            &time_domain,
            RGBColor(200, 30, 30),
            "time-domain inverse (diverges)",
        ),
        (
            &recovery.torque,
            RGBColor(31, 90, 170),
            "frequency domain, GCV",
        ),
        (truth, RGBColor(40, 40, 40), "truth"),
    ];
    for (values, color, label) in series {
        let points: Vec<(f64, f64)> = values
            .iter()
            .zip(&t)
            .filter(|(v, _)| v.is_finite())
            .map(|(v, &t)| (t, log(*v).min(y_top + 1.0)))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(1)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .draw()?;
    // Right: the bounded solution against the truth, linear.
    let std = recovery.deconvolution.forcing_std;
    let lo = truth
        .iter()
        .chain(&recovery.torque)
        .fold(f64::INFINITY, |a, v| a.min(*v))
        - std;
    let hi = truth
        .iter()
        .chain(&recovery.torque)
        .fold(f64::NEG_INFINITY, |a, v| a.max(*v))
        + std;
    let span = hi - lo;
    let mut chart = ChartBuilder::on(&right)
        .caption(
            "frequency domain (±1σ) against the truth, in·lb",
            ("sans-serif", 16),
        )
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t[t.len() - 1], lo - 0.05 * span..hi + 0.05 * span)?;
    chart.configure_mesh().x_desc("time, s").draw()?;
    let torque = &recovery.torque;
    let band: Vec<(f64, f64)> = (0..t.len())
        .map(|k| (t[k], torque[k] + std))
        .chain((0..t.len()).rev().map(|k| (t[k], torque[k] - std)))
        .collect();
    let orange = RGBColor(220, 110, 20);
    chart
        .draw_series(std::iter::once(Polygon::new(
            band,
            orange.mix(0.3).filled(),
        )))?
        .label("±1σ")
        .legend(move |(x, y)| {
            Rectangle::new([(x, y - 4), (x + 16, y + 4)], orange.mix(0.3).filled())
        });
    for (values, color, label) in &series[1..] {
        chart
            .draw_series(LineSeries::new(
                values.iter().zip(&t).map(|(v, &t)| (t, *v)),
                color.stroke_width(1),
            ))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .draw()?;
    root_area.present()?;
    println!("wrote {out}");
    Ok(())
}
