//! Plots of responses: time histories and FRFs (SVG or PNG by extension, atomic).

use super::figures::{
    chart, draw_panels, log_axis, log_tick_label, plot_time_panels, style_mesh, tick_label, PALETTE,
};
use super::{FigureFile, PlotError, TimePanel, Trace};
use crate::model::Model;
use crate::response::Response;
use faer::c64;
use plotters::prelude::*;

const LINE: RGBColor = PALETTE[0];

/// One panel per output of `response`, against time.
pub fn plot_time_histories<'f>(
    model: &Model,
    response: &Response,
    title: &str,
    figure: impl Into<FigureFile<'f>>,
) -> Result<(), PlotError> {
    let times: Vec<f64> = (0..response.len()).map(|k| response.time_s(k)).collect();
    let panels: Vec<TimePanel> = response
        .outputs
        .iter()
        .zip(&response.values)
        .map(|(output, values)| {
            let name = output.column_name(model);
            TimePanel {
                title: format!("{title}: {name}"),
                y_label: format!(
                    "{}, {}",
                    output.quantity(),
                    output.unit(model.units().system)
                ),
                traces: vec![Trace::new(&name, &times, values)],
            }
        })
        .collect();
    plot_time_panels(figure, &panels)
}

/// Magnitude (log scale) and phase (degrees) of an FRF against frequency.
pub fn plot_frf<'f>(
    frequency_hz: &[f64],
    values: &[c64],
    title: &str,
    unit: &str,
    figure: impl Into<FigureFile<'f>>,
) -> Result<(), PlotError> {
    let (f_min, f_max) = match (frequency_hz.first(), frequency_hz.last()) {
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
    draw_panels(figure, 2, |panel, area| {
        if panel == 0 {
            let mut chart = chart(area, format!("{title}: magnitude"))
                .build_cartesian_2d(f_min..f_max, log_axis(m_lo, m_hi))
                .map_err(|e| e.to_string())?;
            style_mesh(&mut chart.configure_mesh())
                .x_desc("frequency, Hz")
                .y_desc(format!("|H|, {unit}"))
                .x_label_formatter(&|v| tick_label(*v, f_max - f_min))
                .y_label_formatter(&|v| log_tick_label(*v))
                .draw()
                .map_err(|e| e.to_string())?;
            let points = frequency_hz
                .iter()
                .zip(&magnitude)
                .map(|(&f, &m)| (f, positive(m)));
            chart
                .draw_series(LineSeries::new(points, LINE.stroke_width(1)))
                .map_err(|e| e.to_string())?;
        } else {
            let mut chart = chart(area, format!("{title}: phase"))
                .build_cartesian_2d(f_min..f_max, -180.0..180.0)
                .map_err(|e| e.to_string())?;
            style_mesh(&mut chart.configure_mesh())
                .x_desc("frequency, Hz")
                .y_desc("phase, deg")
                .x_label_formatter(&|v| tick_label(*v, f_max - f_min))
                .y_label_formatter(&|v| tick_label(*v, 360.0))
                .draw()
                .map_err(|e| e.to_string())?;
            let points = frequency_hz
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
