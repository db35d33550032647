//! Plots of responses: time histories and FRFs (SVG or PNG by extension, atomic).

use super::Response;
use crate::model::Model;
use crate::plot::{draw_panels, padded_range, PlotError};
use faer::c64;
use plotters::prelude::*;
use std::path::Path;

const LINE: RGBColor = RGBColor(31, 90, 170);

/// One panel per output of `response`, against time.
pub fn plot_time_histories(
    model: &Model,
    response: &Response,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let n = response.len();
    let (t_min, t_max) = (response.time_s(0), response.time_s(n.saturating_sub(1)));
    let t_max = if t_max > t_min { t_max } else { t_min + 1.0 };
    draw_panels(path, response.outputs.len(), |panel, area| {
        let output = &response.outputs[panel];
        let values = &response.values[panel];
        let (y_min, y_max) = padded_range(values.iter().copied());
        let caption = format!("{title}: {}", output.column_name(model));
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(t_min..t_max, y_min..y_max)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("time, s")
            .y_desc(format!(
                "{}, {}",
                output.quantity(),
                output.unit(model.units.system)
            ))
            .y_label_formatter(&|v| label(*v, y_max - y_min))
            .draw()
            .map_err(|e| e.to_string())?;
        let points = (0..n).map(|k| (response.time_s(k), values[k]));
        chart
            .draw_series(LineSeries::new(points, LINE.stroke_width(1)))
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// An axis label, with rounding noise around zero shown as 0.
fn label(value: f64, span: f64) -> String {
    if value.abs() < 1e-9 * span {
        "0".into()
    } else {
        format!("{value:.2e}")
    }
}

/// Magnitude (log scale) and phase (degrees) of an FRF against frequency.
pub fn plot_frf(
    freq_hz: &[f64],
    values: &[c64],
    title: &str,
    unit: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (f_min, f_max) = match (freq_hz.first(), freq_hz.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        (Some(&a), _) => (a, a + 1.0),
        _ => (0.0, 1.0),
    };
    let magnitude: Vec<f64> = values.iter().map(|v| v.norm()).collect();
    let largest = magnitude.iter().copied().fold(0.0, f64::max);
    let floor = if largest > 0.0 { largest * 1e-8 } else { 1e-12 };
    let positive = |m: f64| m.max(floor);
    let (m_lo, m_hi) = magnitude
        .iter()
        .map(|&m| positive(m))
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), m| {
            (lo.min(m), hi.max(m))
        });
    let (m_lo, m_hi) = if m_hi > m_lo {
        (m_lo / 1.5, m_hi * 1.5)
    } else {
        (m_lo / 10.0, m_lo * 10.0)
    };
    draw_panels(path, 2, |panel, area| {
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(70);
        if panel == 0 {
            let mut chart = builder
                .caption(format!("{title}: magnitude"), ("sans-serif", 16))
                .build_cartesian_2d(f_min..f_max, (m_lo..m_hi).log_scale())
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("frequency, Hz")
                .y_desc(format!("|H|, {unit}"))
                .y_label_formatter(&|v| format!("{v:.1e}"))
                .draw()
                .map_err(|e| e.to_string())?;
            let points = freq_hz
                .iter()
                .zip(&magnitude)
                .map(|(&f, &m)| (f, positive(m)));
            chart
                .draw_series(LineSeries::new(points, LINE.stroke_width(1)))
                .map_err(|e| e.to_string())?;
        } else {
            let mut chart = builder
                .caption(format!("{title}: phase"), ("sans-serif", 16))
                .build_cartesian_2d(f_min..f_max, -180.0..180.0)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("frequency, Hz")
                .y_desc("phase, deg")
                .draw()
                .map_err(|e| e.to_string())?;
            let points = freq_hz
                .iter()
                .zip(values)
                .map(|(&f, v)| (f, v.arg().to_degrees()));
            chart
                .draw_series(PointSeries::of_element(points, 1, LINE, &|c, s, st| {
                    Circle::new(c, s, st.filled())
                }))
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}
