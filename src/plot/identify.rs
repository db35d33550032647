//! The figure of a modal identification: the stabilization diagram with the
//! identified and the model's frequencies, the identified modes (with their ±1σ)
//! beside the model's in frequency and damping and in amplitude, and the Hankel
//! matrix's singular values.

use super::figures::{chart, draw_panels, log_axis, log_tick_label, style_mesh, tick_label, Area};
use super::PlotError;
use crate::modal::pairing::{Pairing, PredictedMode};
use crate::signal::identify::{Identification, PoleStatus};
use plotters::prelude::*;
use std::path::Path;

const IDENTIFIED: RGBColor = RGBColor(31, 90, 170);
const MODEL: RGBColor = RGBColor(200, 30, 30);
const PARTIAL: RGBColor = RGBColor(40, 150, 60);
const FREQUENCY_ONLY: RGBColor = RGBColor(220, 110, 20);
const NEW: RGBColor = RGBColor(170, 170, 170);

/// Draws a chart's legend at its upper right.
macro_rules! legend {
    ($chart:expr) => {
        $chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())
    };
}

/// Draws the four panels (SVG or PNG by the extension).
pub fn plot_identification(
    identification: &Identification,
    predicted: &[PredictedMode],
    pairing: &Pairing,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    draw_panels(path, 4, |panel, area| match panel {
        0 => stabilization(identification, predicted, title, area),
        1 => damping(identification, predicted, pairing, area),
        2 => amplitudes(identification, predicted, area),
        _ => singular_values(identification, area),
    })
}

fn frequency_range(identification: &Identification, predicted: &[PredictedMode]) -> (f64, f64) {
    let top = identification
        .modes
        .iter()
        .map(|m| m.frequency_hz)
        .chain(predicted.iter().map(|p| p.frequency_hz))
        .fold(0.0, f64::max);
    let high = if identification.band_hz.1.is_finite() {
        identification.band_hz.1
    } else {
        1.05 * top
    };
    (identification.band_hz.0, high.max(1.0))
}

fn stabilization(
    identification: &Identification,
    predicted: &[PredictedMode],
    title: &str,
    area: &Area<'_>,
) -> Result<(), String> {
    let (f_lo, f_hi) = frequency_range(identification, predicted);
    let top = identification.orders.last().copied().unwrap_or(2) as f64 + 2.0;
    let mut chart = chart(area, format!("{title}: stabilization diagram"))
        .build_cartesian_2d(f_lo..f_hi, 0.0..top)
        .map_err(|e| e.to_string())?;
    style_mesh(&mut chart.configure_mesh())
        .x_desc("frequency, Hz")
        .y_desc("model order")
        .x_label_formatter(&|v| tick_label(*v, f_hi - f_lo))
        .y_label_formatter(&|v| tick_label(*v, top))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| e.to_string())?;
    for p in predicted {
        let color = if p.visible() {
            MODEL.mix(1.0)
        } else {
            MODEL.mix(0.3)
        };
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(p.frequency_hz, 0.0), (p.frequency_hz, top)],
                color.stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
    }
    for m in &identification.modes {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(m.frequency_hz, 0.0), (m.frequency_hz, top)],
                IDENTIFIED.mix(0.5).stroke_width(3),
            )))
            .map_err(|e| e.to_string())?;
    }
    let statuses = [
        (PoleStatus::New, NEW, "new", 1),
        (PoleStatus::Frequency, FREQUENCY_ONLY, "f stable", 2),
        (PoleStatus::Damping, PARTIAL, "f, ζ stable", 2),
        (PoleStatus::Stable, IDENTIFIED, "f, ζ, A stable", 3),
    ];
    for (status, color, label, size) in statuses {
        let points = identification
            .diagram
            .iter()
            .filter(|p| p.status == status && p.frequency_hz >= f_lo && p.frequency_hz <= f_hi)
            .map(|p| Circle::new((p.frequency_hz, p.order as f64), size, color.filled()));
        chart
            .draw_series(points)
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, color.filled()));
    }
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(f_lo, -1.0), (f_lo, -1.0)],
            MODEL.stroke_width(1),
        )))
        .map_err(|e| e.to_string())?
        .label("model modes (faint: invisible)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], MODEL.stroke_width(2)));
    legend!(chart)
}

fn damping(
    identification: &Identification,
    predicted: &[PredictedMode],
    pairing: &Pairing,
    area: &Area<'_>,
) -> Result<(), String> {
    let (f_lo, f_hi) = frequency_range(identification, predicted);
    let percent = |z: f64| 100.0 * z;
    let z_top = identification
        .modes
        .iter()
        .map(|m| percent(m.damping_ratio + m.damping_ratio_std))
        .chain(predicted.iter().map(|p| percent(p.damping_ratio)))
        .fold(0.0, f64::max)
        * 1.25;
    let mut chart = chart(area, "identified (±1σ) and model modes")
        .build_cartesian_2d(f_lo..f_hi, 0.0..z_top.max(0.1))
        .map_err(|e| e.to_string())?;
    style_mesh(&mut chart.configure_mesh())
        .x_desc("frequency, Hz")
        .y_desc("damping ratio, %")
        .x_label_formatter(&|v| tick_label(*v, f_hi - f_lo))
        .y_label_formatter(&|v| tick_label(*v, z_top))
        .draw()
        .map_err(|e| e.to_string())?;
    for pair in &pairing.pairs {
        let m = &identification.modes[pair.identified];
        let p = &predicted[pair.model];
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![
                    (m.frequency_hz, percent(m.damping_ratio)),
                    (p.frequency_hz, percent(p.damping_ratio)),
                ],
                BLACK.mix(0.4).stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
    }
    chart
        .draw_series(predicted.iter().map(|p| {
            let style = if p.visible() {
                MODEL.filled()
            } else {
                MODEL.stroke_width(1)
            };
            Rectangle::new(
                [
                    (
                        p.frequency_hz - 0.006 * (f_hi - f_lo),
                        percent(p.damping_ratio) - 0.012 * z_top,
                    ),
                    (
                        p.frequency_hz + 0.006 * (f_hi - f_lo),
                        percent(p.damping_ratio) + 0.012 * z_top,
                    ),
                ],
                style,
            )
        }))
        .map_err(|e| e.to_string())?
        .label("model (hollow: invisible at the outputs)")
        .legend(|(x, y)| Rectangle::new([(x + 4, y - 4), (x + 12, y + 4)], MODEL.filled()));
    for m in &identification.modes {
        let (f, z) = (m.frequency_hz, percent(m.damping_ratio));
        let (sf, sz) = (m.frequency_std_hz, percent(m.damping_ratio_std));
        chart
            .draw_series([
                PathElement::new(vec![(f - sf, z), (f + sf, z)], IDENTIFIED.stroke_width(2)),
                PathElement::new(vec![(f, z - sz), (f, z + sz)], IDENTIFIED.stroke_width(2)),
            ])
            .map_err(|e| e.to_string())?;
    }
    chart
        .draw_series(identification.modes.iter().map(|m| {
            Circle::new(
                (m.frequency_hz, percent(m.damping_ratio)),
                3,
                IDENTIFIED.filled(),
            )
        }))
        .map_err(|e| e.to_string())?
        .label("identified ±1σ")
        .legend(|(x, y)| Circle::new((x + 8, y), 3, IDENTIFIED.filled()));
    legend!(chart)
}

fn amplitudes(
    identification: &Identification,
    predicted: &[PredictedMode],
    area: &Area<'_>,
) -> Result<(), String> {
    let (f_lo, f_hi) = frequency_range(identification, predicted);
    let values = identification
        .modes
        .iter()
        .flat_map(|m| m.amplitudes.iter().map(|a| a.amplitude))
        .chain(predicted.iter().flat_map(|p| p.amplitudes.iter().copied()))
        .chain(predicted.iter().flat_map(|p| p.detectable.iter().copied()))
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
    let (lo, hi) = if hi > 0.0 {
        (lo.max(hi * 1e-6) / 2.0, hi * 2.0)
    } else {
        (1e-6, 1.0)
    };
    let mut chart = chart(area, "amplitude at the first output, window start")
        .build_cartesian_2d(f_lo..f_hi, log_axis(lo, hi))
        .map_err(|e| e.to_string())?;
    style_mesh(&mut chart.configure_mesh())
        .x_desc("frequency, Hz")
        .y_desc("amplitude (output unit)")
        .x_label_formatter(&|v| tick_label(*v, f_hi - f_lo))
        .y_label_formatter(&|v| log_tick_label(*v))
        .draw()
        .map_err(|e| e.to_string())?;
    let first = |v: &[f64]| v.first().copied().unwrap_or(f64::NAN).max(lo);
    chart
        .draw_series(predicted.iter().map(|p| {
            Cross::new(
                (p.frequency_hz, first(&p.detectable)),
                3,
                NEW.stroke_width(1),
            )
        }))
        .map_err(|e| e.to_string())?
        .label("detectable")
        .legend(|(x, y)| Cross::new((x + 8, y), 3, NEW.stroke_width(1)));
    chart
        .draw_series(
            predicted
                .iter()
                .map(|p| Circle::new((p.frequency_hz, first(&p.amplitudes)), 3, MODEL.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("model, predicted")
        .legend(|(x, y)| Circle::new((x + 8, y), 3, MODEL.filled()));
    for m in &identification.modes {
        let Some(a) = m.amplitudes.first() else {
            continue;
        };
        let low = (a.amplitude - a.amplitude_std).max(lo);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![
                    (m.frequency_hz, low),
                    (m.frequency_hz, a.amplitude + a.amplitude_std),
                ],
                IDENTIFIED.stroke_width(2),
            )))
            .map_err(|e| e.to_string())?;
    }
    chart
        .draw_series(identification.modes.iter().filter_map(|m| {
            m.amplitudes.first().map(|a| {
                Circle::new(
                    (m.frequency_hz, a.amplitude.max(lo)),
                    3,
                    IDENTIFIED.filled(),
                )
            })
        }))
        .map_err(|e| e.to_string())?
        .label("identified ±1σ")
        .legend(|(x, y)| Circle::new((x + 8, y), 3, IDENTIFIED.filled()));
    legend!(chart)
}

fn singular_values(identification: &Identification, area: &Area<'_>) -> Result<(), String> {
    let values: Vec<f64> = identification
        .singular_values
        .iter()
        .map(|v| v.max(1e-16))
        .collect();
    let lo = values.iter().copied().fold(1.0, f64::min) / 2.0;
    let count = values.len().max(1) as f64;
    let mut chart = chart(area, "Hankel singular values (relative)")
        .build_cartesian_2d(0.0..count + 1.0, log_axis(lo, 2.0))
        .map_err(|e| e.to_string())?;
    style_mesh(&mut chart.configure_mesh())
        .x_desc("index")
        .x_label_formatter(&|v| tick_label(*v, count))
        .y_label_formatter(&|v| log_tick_label(*v))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            values
                .iter()
                .enumerate()
                .map(|(i, &v)| Circle::new(((i + 1) as f64, v), 2, IDENTIFIED.filled())),
        )
        .map_err(|e| e.to_string())?;
    Ok(())
}
