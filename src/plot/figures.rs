//! The drawing of every figure: the one look (sizes, fonts, grid, palette), panels laid
//! out on an SVG canvas, the PNG rasterization of that SVG, log axes, mode shapes and
//! time histories.

use super::{FigureFile, PlotError, TimePanel};
use crate::modal::Modes;
use crate::model::Model;
use plotters::coord::combinators::{BindKeyPoints, LogCoord, WithKeyPoints};
use plotters::coord::ranged1d::Ranged;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Width of every figure, SVG pixels (11.7 in at 96 px/in): two panels a row.
const FIGURE_WIDTH: u32 = 1120;
/// Height of a panel in a figure of several.
const PANEL_HEIGHT: u32 = 360;
/// Height of a figure of one panel (full width).
const SINGLE_HEIGHT: u32 = 620;
/// Font sizes as plotters takes them (the SVG's are 1/1.24 of these): panel titles,
/// axis names, tick labels and legends.
pub(crate) const TITLE_SIZE: u32 = 20;
pub(crate) const LABEL_SIZE: u32 = 17;
pub(crate) const TICK_SIZE: u32 = 15;
const MAIN_LINE: RGBColor = RGBColor(31, 90, 170);
const BRANCH: RGBColor = RGBColor(220, 110, 20);
/// Colours of the lines of a panel, in order (colour-blind safe: blue, orange, green,
/// purple).
pub(crate) const PALETTE: [RGBColor; 4] = [
    MAIN_LINE,
    BRANCH,
    RGBColor(40, 150, 60),
    RGBColor(150, 40, 150),
];

/// The family plotters measures text in and the SVG names; resvg maps it to the
/// embedded font.
const FAMILY: &str = "sans-serif";

/// DejaVu Sans 2.37 (licence: `assets/fonts/LICENSE-DejaVu.txt`): every plot's text,
/// Greek and combining marks included (θ̈ is θ followed by U+0308).
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font as plotters' `sans-serif` family, once; false if the
/// font does not parse (it always does: a test draws with it).
fn register_fonts() -> bool {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    })
}

/// The drawing area of one panel.
pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Draws a figure of `panels` panels, two a row (a lone panel: the full width), as SVG
/// or, by the file's extension, as a PNG rasterized from that SVG at the figure's dpi.
pub(crate) fn draw_panels<'f>(
    figure: impl Into<FigureFile<'f>>,
    panels: usize,
    mut draw: impl FnMut(usize, &Area<'_>) -> Result<(), String>,
) -> Result<(), PlotError> {
    let figure = figure.into();
    let path = figure.path();
    let shown = path.display().to_string();
    let draw_error = |message: String| PlotError::Draw {
        path: shown.clone(),
        message,
    };
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if extension != "svg" && extension != "png" {
        return Err(PlotError::Format {
            path: shown,
            extension,
        });
    }
    if !register_fonts() {
        return Err(draw_error("the embedded font does not parse".to_string()));
    }
    let columns = if panels > 1 { 2 } else { 1 };
    let rows = panels.div_ceil(columns).max(1);
    let height = if panels > 1 {
        PANEL_HEIGHT * rows as u32
    } else {
        SINGLE_HEIGHT
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (FIGURE_WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(e.to_string()))?;
        // Two panels a row; an odd last panel takes its row's whole width (no empty
        // cell beside it).
        let mut areas = Vec::with_capacity(panels);
        for (row, band) in root.split_evenly((rows, 1)).into_iter().enumerate() {
            let in_row = (panels - row * columns).min(columns);
            areas.extend(band.split_evenly((1, in_row)));
        }
        for (i, area) in areas.iter().enumerate() {
            draw(i, &area.margin(4, 4, 6, 6)).map_err(draw_error)?;
        }
        root.present().map_err(|e| draw_error(e.to_string()))?;
    }
    let bytes = if extension == "png" {
        rasterize(&svg, figure.dpi()).map_err(draw_error)?
    } else {
        svg.into_bytes()
    };
    Ok(crate::io::write_bytes(path, &bytes)?)
}

/// The font database of the rasterizer: the embedded DejaVu Sans, as every family.
fn raster_fonts() -> std::sync::Arc<resvg::usvg::fontdb::Database> {
    static FONTS: std::sync::OnceLock<std::sync::Arc<resvg::usvg::fontdb::Database>> =
        std::sync::OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut fonts = resvg::usvg::fontdb::Database::new();
            fonts.load_font_data(DEJAVU_SANS.to_vec());
            fonts.set_sans_serif_family("DejaVu Sans");
            std::sync::Arc::new(fonts)
        })
        .clone()
}

/// A PNG of `svg` at `dpi` (96 dpi: one pixel per SVG pixel), on white.
pub(crate) fn rasterize(svg: &str, dpi: u32) -> Result<Vec<u8>, String> {
    use resvg::{tiny_skia, usvg};
    let options = usvg::Options {
        font_family: "DejaVu Sans".to_string(),
        fontdb: raster_fonts(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| format!("SVG: {e}"))?;
    let scale = dpi as f32 / 96.0;
    let size = tree.size();
    let (width, height) = (
        (size.width() * scale).ceil() as u32,
        (size.height() * scale).ceil() as u32,
    );
    let mut pixmap = tiny_skia::Pixmap::new(width.max(1), height.max(1))
        .ok_or_else(|| format!("no {width} × {height} px image"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap.encode_png().map_err(|e| format!("PNG: {e}"))
}

/// A chart on `area` in the common look: the title above, room for tick labels and
/// axis names.
pub(crate) fn chart<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: impl AsRef<str>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title.as_ref(), (FAMILY, TITLE_SIZE))
        .margin(8)
        .x_label_area_size(50)
        .y_label_area_size(86);
    builder
}

/// The common look of a mesh: darker lines at the labelled ticks, faint ones between,
/// the fonts of axis names and tick labels.
pub(crate) fn style_mesh<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut plotters::chart::MeshStyle<'a, 'b, X, Y, DB>,
) -> &'m mut plotters::chart::MeshStyle<'a, 'b, X, Y, DB> {
    mesh.bold_line_style(BLACK.mix(0.22))
        .light_line_style(BLACK.mix(0.07))
        .axis_desc_style((FAMILY, LABEL_SIZE))
        .label_style((FAMILY, TICK_SIZE))
        .max_light_lines(4)
}

/// A legend in the common look, at `position`.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.4))
        .label_font((FAMILY, TICK_SIZE))
        .position(position)
        .draw()
        .map_err(|e| e.to_string())
}

/// Mode shapes against station, one panel per mode, as the memorandum's Appendices B
/// and D draw them: the main line solid, branch springs in another colour.
pub fn mode_shapes<'f>(
    model: &Model,
    modes: &Modes,
    selected: &[usize],
    figure: impl Into<FigureFile<'f>>,
) -> Result<(), PlotError> {
    let on_line = super::main_line(model);
    let stations: Vec<f64> = model.joints().iter().map(|j| j.station).collect();
    let (x_min, x_max) = padded_range(stations.iter().copied());
    let station_label = format!("station, {}", model.units().station.label());
    draw_panels(figure, selected.len(), |panel, area| {
        let r = selected[panel];
        let shape: Vec<f64> = (0..model.len()).map(|j| modes.component(r, j)).collect();
        let (y_min, y_max) = padded_range(shape.iter().copied());
        let title = match modes.elastic_index(r) {
            Some(e) => format!("mode {e}: {:.2} Hz", modes.frequency_hz[r]),
            None => "rigid-body mode: 0 Hz".to_string(),
        };
        let mut chart = chart(area, title)
            .build_cartesian_2d(x_min..x_max, y_min..y_max)
            .map_err(|e| e.to_string())?;
        style_mesh(&mut chart.configure_mesh())
            .x_desc(station_label.as_str())
            .y_desc("φ (unit generalized mass)")
            .x_label_formatter(&|v| tick_label(*v, x_max - x_min))
            .y_label_formatter(&|v| tick_label(*v, y_max - y_min))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x_min, 0.0), (x_max, 0.0)],
                BLACK.mix(0.3),
            )))
            .map_err(|e| e.to_string())?;
        for (s, spring) in model.springs().iter().enumerate() {
            let ends = vec![
                (stations[spring.a], shape[spring.a]),
                (stations[spring.b], shape[spring.b]),
            ];
            let style = if on_line[s] {
                MAIN_LINE.stroke_width(2)
            } else {
                BRANCH.stroke_width(1)
            };
            chart
                .draw_series(std::iter::once(PathElement::new(ends, style)))
                .map_err(|e| e.to_string())?;
        }
        chart
            .draw_series(
                stations
                    .iter()
                    .zip(&shape)
                    .map(|(&x, &y)| Circle::new((x, y), 2, MAIN_LINE.filled())),
            )
            .map_err(|e| e.to_string())?;
        let named = model
            .points()
            .values()
            .filter_map(|&id| model.joint_index(id));
        chart
            .draw_series(named.map(|j| {
                Text::new(
                    model.joints()[j].id.to_string(),
                    (stations[j], shape[j]),
                    (FAMILY, TICK_SIZE).into_font().color(&BLACK),
                )
            }))
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// A tick label of a linear axis spanning `span`: the decimals the tick spacing (about
/// a tenth of the span) needs, scientific notation past 10⁵ or below 10⁻³, round-off
/// about zero shown as 0.
pub(crate) fn tick_label(value: f64, span: f64) -> String {
    if !(value.is_finite() && span.is_finite() && span > 0.0) {
        return format!("{value}");
    }
    if value.abs() < 1e-9 * span {
        return "0".to_string();
    }
    let magnitude = value.abs().max(span);
    if !(1e-3..1e5).contains(&magnitude) {
        return format!("{value:.1e}");
    }
    let decimals = (-(span / 10.0).log10().floor()).max(0.0) as usize;
    format!("{value:.decimals$}")
}

/// A range covering the values with 5 % margins (and a non-empty span).
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = if hi > lo {
        hi - lo
    } else {
        lo.abs().max(1e-12)
    };
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Time histories, one panel each, two panels per row (SVG or PNG by extension).
pub fn plot_time_panels<'f>(
    figure: impl Into<FigureFile<'f>>,
    panels: &[TimePanel<'_>],
) -> Result<(), PlotError> {
    draw_panels(figure, panels.len(), |index, area| {
        draw_time_panel(&panels[index], area)
    })
}

fn draw_time_panel(panel: &TimePanel<'_>, area: &Area<'_>) -> Result<(), String> {
    let times = || panel.traces.iter().flat_map(|t| t.times_s.iter().copied());
    let t_min = times().fold(f64::INFINITY, f64::min);
    let t_max = times().fold(f64::NEG_INFINITY, f64::max);
    let (t_min, t_max) = if t_max > t_min {
        (t_min, t_max)
    } else {
        (0.0, 1.0)
    };
    let values = panel.traces.iter().flat_map(|t| {
        let band = |k: usize| t.band.map_or(0.0, |b| b[k]);
        (0..t.values.len()).flat_map(move |k| [t.values[k] - band(k), t.values[k] + band(k)])
    });
    let (y_min, y_max) = padded_range(values);
    let mut chart = chart(area, &panel.title)
        .build_cartesian_2d(t_min..t_max, y_min..y_max)
        .map_err(|e| e.to_string())?;
    style_mesh(&mut chart.configure_mesh())
        .x_desc("time, s")
        .y_desc(&panel.y_label)
        .x_label_formatter(&|v| tick_label(*v, t_max - t_min))
        .y_label_formatter(&|v| tick_label(*v, y_max - y_min))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, trace) in panel.traces.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        if let Some(band) = trace.band {
            let upper =
                (0..trace.values.len()).map(|k| (trace.times_s[k], trace.values[k] + band[k]));
            let lower = (0..trace.values.len())
                .rev()
                .map(|k| (trace.times_s[k], trace.values[k] - band[k]));
            let outline: Vec<(f64, f64)> = upper.chain(lower).collect();
            let shade = color.mix(0.3).filled();
            chart
                .draw_series(std::iter::once(Polygon::new(outline, shade)))
                .map_err(|e| e.to_string())?
                .label(format!("{} ±1σ", trace.label))
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], shade));
        }
        let points = trace
            .times_s
            .iter()
            .copied()
            .zip(trace.values.iter().copied());
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(1)))
            .map_err(|e| e.to_string())?
            .label(trace.label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// A log axis over `lo..hi` with the ticks of [`log_ticks`].
pub(crate) fn log_axis(lo: f64, hi: f64) -> WithKeyPoints<LogCoord<f64>> {
    let (labelled, minor) = log_ticks(lo, hi);
    (lo..hi)
        .log_scale()
        .with_key_points(labelled)
        .with_light_points(minor)
}

/// The ticks of a log axis over `lo..hi` (0 < lo < hi): labelled ones, with their grid
/// lines, at 10ᵏ (and at 2 and 5 × 10ᵏ over less than two decades, 2, 3 and 5 × 10ᵏ
/// within one); faint grid lines at the other m × 10ᵏ, m = 2…9, and nowhere else (none
/// over more than four decades, where they would grey the panel).
pub(crate) fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut labelled, mut minor) = (Vec::new(), Vec::new());
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return (labelled, minor);
    }
    let decades = (hi / lo).log10();
    let named: &[u32] = if decades < 1.0 {
        &[1, 2, 3, 5]
    } else if decades < 2.0 {
        &[1, 2, 5]
    } else {
        &[1]
    };
    for k in (lo.log10().floor() as i32)..=(hi.log10().ceil() as i32) {
        for m in 1..=9u32 {
            let value = f64::from(m) * 10f64.powi(k);
            if value < lo * (1.0 - 1e-12) || value > hi * (1.0 + 1e-12) {
                continue;
            }
            if named.contains(&m) {
                labelled.push(value);
            } else if decades <= 4.0 {
                minor.push(value);
            }
        }
    }
    if labelled.len() < 2 {
        // A range too narrow for round ticks: label its ends.
        labelled = vec![lo, hi];
    }
    (labelled, minor)
}

/// The label of a log-axis tick: a decimal number of at most three significant digits
/// between 10⁻³ and 10⁵, `m×10ᵏ` outside.
pub(crate) fn log_tick_label(value: f64) -> String {
    if !(value.is_finite() && value > 0.0) {
        return String::new();
    }
    let k = value.log10().floor() as i32;
    if (1e-3..1e5).contains(&value) {
        let decimals = (2 - k).max(0) as usize;
        let text = format!("{value:.decimals$}");
        let text = if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.')
        } else {
            &text
        };
        return text.to_string();
    }
    let mantissa = value / 10f64.powi(k);
    let exponent: String = k
        .to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            d => ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'][d as usize - '0' as usize],
        })
        .collect();
    if (mantissa - 1.0).abs() < 1e-9 {
        format!("10{exponent}")
    } else {
        format!("{}×10{exponent}", (mantissa * 100.0).round() / 100.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark pixels of `text` drawn at 64 px through the figures' path (plotters' SVG,
    /// rasterized at 96 dpi), as (x, y).
    fn ink(text: &str) -> Vec<(u32, u32)> {
        let (w, h) = (160u32, 160u32);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            assert!(register_fonts());
            root.fill(&WHITE).unwrap();
            let style = (FAMILY, 64).into_font().color(&BLACK);
            root.draw_text(text, &style, (20, 60)).unwrap();
            root.present().unwrap();
        }
        let png = rasterize(&svg, 96).unwrap();
        let image = decode_png(&png);
        let mut dark = Vec::new();
        for y in 0..image.height() {
            for x in 0..image.width() {
                if image.pixel(x, y).unwrap().red() < 128 {
                    dark.push((x, y));
                }
            }
        }
        dark
    }

    fn decode_png(png: &[u8]) -> resvg::tiny_skia::Pixmap {
        resvg::tiny_skia::Pixmap::decode_png(png).unwrap()
    }

    #[test]
    fn combining_diaeresis_sits_over_its_letter_in_png() {
        let theta = ink("θ");
        let theta_ddot = ink("θ\u{308}");
        assert!(!theta.is_empty());
        let (x_lo, x_hi) = theta
            .iter()
            .fold((u32::MAX, 0), |(lo, hi), &(x, _)| (lo.min(x), hi.max(x)));
        let top = theta.iter().map(|&(_, y)| y).min().unwrap();
        let dots: Vec<_> = theta_ddot.iter().filter(|p| !theta.contains(p)).collect();
        assert!(dots.len() > 20, "the dots are drawn: {} pixels", dots.len());
        for &&(x, y) in &dots {
            assert!(
                (x_lo..=x_hi).contains(&x),
                "dot pixel ({x}, {y}) beside θ ({x_lo}..{x_hi})"
            );
            assert!(y < top, "dot pixel ({x}, {y}) not above θ's top {top}");
        }
    }

    #[test]
    fn log_ticks_label_round_values_and_grid_only_the_other_multiples() {
        // 3.3–300 Hz, under two decades: labels at 1, 2, 5 × 10ᵏ, grid at the rest.
        let (labelled, minor) = log_ticks(3.3, 300.0);
        assert_eq!(labelled, [5.0, 10.0, 20.0, 50.0, 100.0, 200.0]);
        let expected_minor = [
            4.0, 6.0, 7.0, 8.0, 9.0, 30.0, 40.0, 60.0, 70.0, 80.0, 90.0, 300.0,
        ];
        assert_eq!(minor.len(), expected_minor.len(), "{minor:?}");
        for (a, b) in minor.iter().zip(expected_minor) {
            assert!((a - b).abs() < 1e-9 * b, "{a} vs {b}");
        }
        // Three decades: labels at the decades only, each once; the grid at m = 2…9.
        let (labelled, minor) = log_ticks(0.05, 80.0);
        assert_eq!(labelled.len(), 3, "{labelled:?}");
        for (a, b) in labelled.iter().zip([0.1, 1.0, 10.0]) {
            assert!((a - b).abs() < 1e-12 * b);
        }
        for v in &minor {
            let mantissa = v / 10f64.powf(v.log10().floor());
            let m = mantissa.round();
            assert!(
                (2.0..=9.0).contains(&m) && (mantissa - m).abs() < 1e-9,
                "{v}"
            );
        }
        let labels: Vec<String> = labelled.iter().map(|&v| log_tick_label(v)).collect();
        assert_eq!(labels, ["0.1", "1", "10"]);
        // Six decades: no minor lines at all.
        assert!(log_ticks(1e-8, 1e-2).1.is_empty());
    }

    #[test]
    fn tick_labels_read_as_numbers() {
        assert_eq!(log_tick_label(0.2), "0.2");
        assert_eq!(log_tick_label(0.05), "0.05");
        assert_eq!(log_tick_label(200.0), "200");
        assert_eq!(log_tick_label(1e-5), "10⁻⁵");
        assert_eq!(log_tick_label(2e6), "2×10⁶");
        assert_eq!(tick_label(0.15, 0.45), "0.15");
        assert_eq!(tick_label(-10000.0, 12000.0), "-10000");
        assert_eq!(tick_label(1e-18, 0.45), "0");
        assert_eq!(tick_label(2e5, 4e5), "2.0e5");
    }
}
