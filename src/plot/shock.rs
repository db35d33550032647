//! Log-log plots of shock response spectra and test specifications (SVG or PNG by
//! extension, atomic).

use super::figures::{chart, draw_legend, draw_panels, log_axis, log_tick_label, style_mesh};
use super::{FigureFile, PlotError, SpecPlot};
use crate::shock::Specification;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

const LINE: RGBColor = RGBColor(31, 90, 170);
const FLIGHT: RGBColor = RGBColor(140, 140, 140);
const ENVELOPE: RGBColor = RGBColor(220, 110, 20);
const SPEC: RGBColor = RGBColor(0, 0, 0);
const SYNTHESIZED: RGBColor = RGBColor(200, 30, 30);

/// One log-log panel per named spectrum, against natural frequency. Values at or below
/// zero are drawn at the bottom of the axis (a log axis has no zero).
pub fn plot_srs<'f>(
    frequency_hz: &[f64],
    spectra: &[(String, Vec<f64>)],
    y_label: &str,
    figure: impl Into<FigureFile<'f>>,
) -> Result<(), PlotError> {
    let (f_lo, f_hi) = log_range(frequency_hz.iter().copied());
    draw_panels(figure, spectra.len(), |panel, area| {
        let (name, values) = &spectra[panel];
        let (y_lo, y_hi) = log_range(values.iter().copied());
        let mut chart = chart(area, format!("SRS: {name}"))
            .build_cartesian_2d(log_axis(f_lo, f_hi), log_axis(y_lo, y_hi))
            .map_err(|e| e.to_string())?;
        style_mesh(&mut chart.configure_mesh())
            .x_desc("natural frequency, Hz")
            .y_desc(y_label)
            .x_label_formatter(&|v| log_tick_label(*v))
            .y_label_formatter(&|v| log_tick_label(*v))
            .draw()
            .map_err(|e| e.to_string())?;
        let points = frequency_hz
            .iter()
            .zip(values)
            .map(|(&f, &v)| (f, v.max(y_lo)));
        chart
            .draw_series(LineSeries::new(points, LINE.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// One log-log panel: each flight's SRS (thin grey), the envelope with its margin
/// (orange), the straight-line spec (black) with its tolerance band (dashed) and the
/// synthesized transient's SRS (red) when given, with a legend naming each.
pub fn plot_spec<'f>(
    spec: &Specification,
    plot: &SpecPlot,
    figure: impl Into<FigureFile<'f>>,
) -> Result<(), PlotError> {
    let f = &spec.frequency_hz;
    let (f_lo, f_hi) = log_range(f.iter().copied());
    let band = |db: f64| -> Vec<(f64, f64)> {
        let gain = 10f64.powf(db / 20.0);
        spec.line
            .breakpoints
            .iter()
            .map(|b| (b.frequency_hz, b.level * gain))
            .collect()
    };
    let (low, high) = (band(plot.band_db.0), band(plot.band_db.1));
    let values = plot.flights.iter().flat_map(|(_, v)| v.iter());
    let all = values.chain(&spec.level).copied();
    let (y_lo, y_hi) = log_range(
        all.chain(high.iter().map(|p| p.1))
            .chain(low.iter().map(|p| p.1)),
    );
    draw_panels(figure, 1, |_, area| {
        let title = format!(
            "Test spec: {} envelope of {} flight(s) + {} dB",
            spec.kind.name(),
            spec.flights,
            spec.margin_db
        );
        let mut chart = chart(area, title)
            .build_cartesian_2d(log_axis(f_lo, f_hi), log_axis(y_lo, y_hi))
            .map_err(|e| e.to_string())?;
        style_mesh(&mut chart.configure_mesh())
            .x_desc("natural frequency, Hz")
            .y_desc(plot.y_label)
            .x_label_formatter(&|v| log_tick_label(*v))
            .y_label_formatter(&|v| log_tick_label(*v))
            .draw()
            .map_err(|e| e.to_string())?;
        let curve = |v: &[f64]| -> Vec<(f64, f64)> {
            f.iter().zip(v).map(|(&x, &y)| (x, y.max(y_lo))).collect()
        };
        let key = |color: RGBColor| {
            move |(x, y): (i32, i32)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            }
        };
        for (i, (_, values)) in plot.flights.iter().enumerate() {
            let series = chart
                .draw_series(LineSeries::new(curve(values), FLIGHT.stroke_width(1)))
                .map_err(|e| e.to_string())?;
            if i == 0 {
                series.label("flights").legend(key(FLIGHT));
            }
        }
        chart
            .draw_series(LineSeries::new(
                curve(&spec.level),
                ENVELOPE.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("{} + {} dB", spec.kind.name(), spec.margin_db))
            .legend(key(ENVELOPE));
        chart
            .draw_series(LineSeries::new(band(0.0), SPEC.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("spec")
            .legend(key(SPEC));
        // A spec plotted alone (`beco spec`) has no tolerance band: no dashed lines.
        let edges = if plot.band_db == (0.0, 0.0) {
            Vec::new()
        } else {
            vec![&low, &high]
        };
        for (i, edge) in edges.into_iter().enumerate() {
            let series = chart
                .draw_series(DashedLineSeries::new(
                    edge.iter().copied(),
                    6,
                    4,
                    SPEC.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
            if i == 0 {
                series
                    .label(format!(
                        "tolerance {:+}/{:+} dB",
                        plot.band_db.0, plot.band_db.1
                    ))
                    .legend(|(x, y)| {
                        DashedPathElement::new(
                            vec![(x, y), (x + 20, y)],
                            6,
                            4,
                            SPEC.stroke_width(1),
                        )
                    });
            }
        }
        if let Some(values) = plot.synthesized {
            chart
                .draw_series(LineSeries::new(curve(values), SYNTHESIZED.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label("synthesized")
                .legend(key(SYNTHESIZED));
        }
        // Upper left: the spectra rise from low levels at the low frequencies.
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)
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
