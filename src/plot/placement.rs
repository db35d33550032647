//! The sensor-placement figure: predicted recovery error along the station axis for an
//! accelerometer and for a strain gauge at each place (log scale), the nodal points of
//! the in-band modes, and the flown sensors.

use super::figures::{chart, draw_panels, log_axis, log_tick_label, style_mesh, tick_label};
use super::{PlacementFigure, PlotError};
use plotters::prelude::*;
use std::path::Path;

const ACCELEROMETER: RGBColor = RGBColor(31, 90, 170);
const STRAIN: RGBColor = RGBColor(200, 30, 30);
const NODE: RGBColor = RGBColor(120, 120, 120);
const FLOWN: RGBColor = RGBColor(0, 0, 0);

/// Draws `figure` to `path` (.svg or .png).
pub fn plot_placement(figure: &PlacementFigure<'_>, path: &Path) -> Result<(), PlotError> {
    let points = figure.accelerometers.iter().chain(&figure.strain_gauges);
    let stations: Vec<f64> = points
        .clone()
        .map(|p| p.station)
        .chain(figure.nodes.iter().map(|n| n.1))
        .filter(|s| s.is_finite())
        .collect();
    let (s_lo, s_hi) = stations
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &s| {
            (l.min(s), h.max(s))
        });
    let pad = 0.03 * (s_hi - s_lo).max(1.0);
    let (s_lo, s_hi) = (s_lo - pad, s_hi + pad);
    let errors = points.flat_map(|p| {
        let (lo, hi) = p.spread.unwrap_or((p.error, p.error));
        [p.error, lo, hi]
    });
    let (e_lo, e_hi) = errors
        .chain(figure.flown.iter().map(|f| f.error))
        .filter(|e| e.is_finite() && *e > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(l, h), e| (l.min(e), h.max(e)));
    let (e_lo, e_hi) = if e_lo.is_finite() {
        (e_lo / 1.5, e_hi * 1.5)
    } else {
        (1e-3, 1.0)
    };
    draw_panels(path, 1, |_, area| {
        let mut chart = chart(area, figure.title)
            .build_cartesian_2d(s_lo..s_hi, log_axis(e_lo, e_hi))
            .map_err(|e| e.to_string())?;
        style_mesh(&mut chart.configure_mesh())
            .x_desc(figure.station_label.as_str())
            .x_label_formatter(&|v| tick_label(*v, s_hi - s_lo))
            .y_desc("predicted band-L2 error of the torque")
            .y_label_formatter(&|v| log_tick_label(*v))
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, &(mode, station)) in figure.nodes.iter().enumerate() {
            let series = chart
                .draw_series(DashedLineSeries::new(
                    [(station, e_lo), (station, e_hi)],
                    4,
                    4,
                    NODE.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
            if i == 0 {
                series.label("nodal points (mode no.)").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], NODE.stroke_width(1))
                });
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{mode}"),
                    (station, e_hi / 1.3),
                    ("sans-serif", 11).into_font().color(&NODE),
                )))
                .map_err(|e| e.to_string())?;
        }
        let kinds = [
            ("accelerometer", &figure.accelerometers, ACCELEROMETER),
            ("strain gauge", &figure.strain_gauges, STRAIN),
        ];
        for (label, points, color) in kinds {
            if points.is_empty() {
                continue;
            }
            let mut sorted: Vec<_> = points.iter().filter(|p| p.error > 0.0).collect();
            // One line per branch, along its stations (they run on past the main
            // line's, and a line across both would zigzag).
            sorted.sort_by(|a, b| {
                a.branch
                    .cmp(&b.branch)
                    .then(a.station.total_cmp(&b.station))
            });
            let spread: Vec<(f64, f64, f64)> = sorted
                .iter()
                .filter_map(|p| p.spread.map(|(lo, hi)| (p.station, lo, hi)))
                .collect();
            for (s, lo, hi) in spread {
                chart
                    .draw_series(LineSeries::new(
                        [(s, lo.max(e_lo)), (s, hi)],
                        color.mix(0.4).stroke_width(3),
                    ))
                    .map_err(|e| e.to_string())?;
            }
            for branch in sorted.chunk_by(|a, b| a.branch == b.branch) {
                let style = if branch[0].branch == 0 {
                    color.stroke_width(1)
                } else {
                    color.mix(0.6).stroke_width(1)
                };
                chart
                    .draw_series(LineSeries::new(
                        branch.iter().map(|p| (p.station, p.error)),
                        style,
                    ))
                    .map_err(|e| e.to_string())?;
            }
            chart
                .draw_series(
                    sorted
                        .iter()
                        .map(|p| Circle::new((p.station, p.error), 3, color.filled())),
                )
                .map_err(|e| e.to_string())?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
        }
        if let Some(flown) = &figure.flown {
            chart
                .draw_series(
                    flown
                        .stations
                        .iter()
                        .map(|&s| TriangleMarker::new((s, flown.error), 7, FLOWN.filled())),
                )
                .map_err(|e| e.to_string())?
                .label(flown.label.as_str())
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, FLOWN.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}
