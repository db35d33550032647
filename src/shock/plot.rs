//! Log-log plots of shock response spectra (SVG or PNG by extension, atomic).

use crate::plot::{draw_panels, PlotError};
use plotters::prelude::*;
use std::path::Path;

const LINE: RGBColor = RGBColor(31, 90, 170);

/// One log-log panel per named spectrum, against natural frequency. Values at or below
/// zero are drawn at the bottom of the axis (a log axis has no zero).
pub fn plot_srs(
    freq_hz: &[f64],
    spectra: &[(String, Vec<f64>)],
    y_label: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (f_lo, f_hi) = log_range(freq_hz.iter().copied());
    draw_panels(path, spectra.len(), |panel, area| {
        let (name, values) = &spectra[panel];
        let (y_lo, y_hi) = log_range(values.iter().copied());
        let mut chart = ChartBuilder::on(area)
            .caption(format!("SRS: {name}"), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d((f_lo..f_hi).log_scale(), (y_lo..y_hi).log_scale())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("natural frequency, Hz")
            .y_desc(y_label)
            .x_label_formatter(&|v| format!("{v:.3}"))
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .draw()
            .map_err(|e| e.to_string())?;
        let points = freq_hz.iter().zip(values).map(|(&f, &v)| (f, v.max(y_lo)));
        chart
            .draw_series(LineSeries::new(points, LINE.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// A log-axis range over the positive finite values, widened by a factor 1.5 (a decade
/// each way when they are all equal or none is positive).
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        (0.1, 10.0)
    } else if hi > lo {
        (lo / 1.5, hi * 1.5)
    } else {
        (lo / 10.0, lo * 10.0)
    }
}
