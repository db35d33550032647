//! The drawing of every figure: panels, the run-time SVG/PNG backend, mode shapes and
//! time histories.

use super::{PlotError, TimePanel};
use crate::modal::Modes;
use crate::model::Model;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::DrawingErrorKind;
use std::path::Path;

const PANEL_WIDTH: u32 = 560;
const PANEL_HEIGHT: u32 = 320;
const MAIN_LINE: RGBColor = RGBColor(31, 90, 170);
const BRANCH: RGBColor = RGBColor(220, 110, 20);

/// DejaVu Sans 2.37 (licence: `assets/fonts/LICENSE-DejaVu.txt`): every plot's text,
/// Greek and combining marks included (θ̈ is θ followed by U+0308).
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font as plotters' `sans-serif` family, once; false if the
/// font does not parse (it always does: a test draws with it).
fn register_fonts() -> bool {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, DEJAVU_SANS).is_ok()
    })
}

/// Draws a figure of `panels` panels, two per row, as SVG or PNG.
pub(crate) fn draw_panels(
    path: &Path,
    panels: usize,
    mut draw: impl FnMut(usize, &DrawingArea<DynBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    let shown = path.display().to_string();
    if !register_fonts() {
        return Err(PlotError::Draw {
            path: shown,
            message: "the embedded font does not parse".to_string(),
        });
    }
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let columns = if panels > 1 { 2 } else { 1 };
    let rows = panels.div_ceil(columns).max(1);
    let size = (PANEL_WIDTH * columns as u32, PANEL_HEIGHT * rows as u32);
    let render = |temporary: &Path| -> Result<(), PlotError> {
        let draw_error = |e: String| PlotError::Draw {
            path: shown.clone(),
            message: e,
        };
        let mut draw_on = |root: DrawingArea<DynBackend<'_>, Shift>| -> Result<(), PlotError> {
            root.fill(&WHITE).map_err(|e| draw_error(e.to_string()))?;
            let areas = root.split_evenly((rows, columns));
            for (i, area) in areas.iter().enumerate().take(panels) {
                draw(i, area).map_err(draw_error)?;
            }
            root.present().map_err(|e| draw_error(e.to_string()))
        };
        match extension.as_str() {
            "svg" => draw_on(DynBackend::Svg(SVGBackend::new(temporary, size)).into_drawing_area()),
            "png" => {
                draw_on(DynBackend::Bitmap(BitMapBackend::new(temporary, size)).into_drawing_area())
            }
            _ => Err(PlotError::Format {
                path: shown.clone(),
                extension: extension.clone(),
            }),
        }
    };
    crate::io::write_atomically(path, render).map_err(|e| match e {
        PlotError::Io { source, .. } => PlotError::Io {
            path: shown.clone(),
            source,
        },
        other => other,
    })
}

/// A backend chosen at run time: SVG or PNG.
pub(crate) enum DynBackend<'a> {
    Svg(SVGBackend<'a>),
    Bitmap(BitMapBackend<'a>),
}

macro_rules! forward {
    ($self:ident, $b:ident => $call:expr) => {
        match $self {
            DynBackend::Svg($b) => $call.map_err(convert_error),
            DynBackend::Bitmap($b) => $call.map_err(convert_error),
        }
    };
}

fn convert_error<E: std::error::Error + Send + Sync>(
    e: DrawingErrorKind<E>,
) -> DrawingErrorKind<std::io::Error> {
    match e {
        DrawingErrorKind::DrawingError(inner) => {
            DrawingErrorKind::DrawingError(std::io::Error::other(inner.to_string()))
        }
        DrawingErrorKind::FontError(f) => DrawingErrorKind::FontError(f),
    }
}

impl plotters::prelude::DrawingBackend for DynBackend<'_> {
    type ErrorType = std::io::Error;

    fn get_size(&self) -> (u32, u32) {
        match self {
            DynBackend::Svg(b) => b.get_size(),
            DynBackend::Bitmap(b) => b.get_size(),
        }
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.ensure_prepared())
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.present())
    }

    fn draw_pixel(
        &mut self,
        point: (i32, i32),
        color: plotters_backend::BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.draw_pixel(point, color))
    }

    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: (i32, i32),
        to: (i32, i32),
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.draw_line(from, to, style))
    }

    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: (i32, i32),
        bottom_right: (i32, i32),
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.draw_rect(upper_left, bottom_right, style, fill))
    }

    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = (i32, i32)>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.draw_path(path, style))
    }

    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: (i32, i32),
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.draw_circle(center, radius, style, fill))
    }

    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = (i32, i32)>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        forward!(self, b => b.fill_polygon(vert, style))
    }

    fn draw_text<TStyle: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: (i32, i32),
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        match self {
            DynBackend::Svg(b) => b.draw_text(text, style, pos).map_err(convert_error),
            DynBackend::Bitmap(b) => draw_bitmap_text(b, text, style, pos).map_err(convert_error),
        }
    }

    fn estimate_text_size<TStyle: plotters_backend::BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        match self {
            DynBackend::Svg(b) => b.estimate_text_size(text, style).map_err(convert_error),
            DynBackend::Bitmap(b) => b.estimate_text_size(text, style).map_err(convert_error),
        }
    }
}

/// The embedded font, parsed once.
fn font() -> &'static ab_glyph::FontRef<'static> {
    static FONT: std::sync::OnceLock<ab_glyph::FontRef<'static>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| ab_glyph::FontRef::try_from_slice(DEJAVU_SANS).expect("DejaVu Sans parses"))
}

/// Draws `text` on a bitmap as plotters' default text path does (layout box, anchor,
/// rotation, clipping, alpha), but puts each glyph at its own side bearing and each
/// combining mark over its letter. plotters' `ab_glyph` renderer starts every outline at
/// the pen position, which moves a combining mark (U+0308, the dots of θ̈: zero advance,
/// negative bearing) beside its letter instead of over it.
fn draw_bitmap_text<TStyle: plotters_backend::BackendTextStyle>(
    backend: &mut BitMapBackend<'_>,
    text: &str,
    style: &TStyle,
    pos: (i32, i32),
) -> Result<(), DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>> {
    use ab_glyph::{Font as _, ScaleFont as _};
    use plotters_backend::text_anchor::{HPos, VPos};
    let color = style.color();
    if color.alpha == 0.0 {
        return Ok(());
    }
    let ((min_x, min_y), (max_x, max_y)) = style
        .layout_box(text)
        .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
    let (width, height) = (max_x - min_x, max_y - min_y);
    let dx = match style.anchor().h_pos {
        HPos::Left => 0,
        HPos::Right => -width,
        HPos::Center => -width / 2,
    };
    let dy = match style.anchor().v_pos {
        VPos::Top => 0,
        VPos::Center => -height / 2,
        VPos::Bottom => -height,
    };
    let rotation = style.transform();
    let (w, h) = backend.get_size();
    let size = style.size() as f32;
    let font = font().as_scaled(size);
    let mut pen = 0f32;
    let mut previous = None;
    let mut base: Option<ab_glyph::Rect> = None;
    for c in text.chars() {
        let id = font.glyph_id(c);
        let mut glyph = id.with_scale_and_position(font.scale(), ab_glyph::point(pen, 0.0));
        let mark = is_combining_mark(c);
        if !mark {
            if let Some(p) = previous {
                pen += font.kern(p, id);
                glyph.position.x = pen;
            }
            previous = Some(id);
            pen += font.h_advance(id);
        }
        let Some(mut outline) = font.outline_glyph(glyph.clone()) else {
            continue;
        };
        if let (true, Some(base)) = (mark, base) {
            // A mark centred over its letter, clear of the letter's top (the font's
            // marks sit at x-height, over a tall letter like θ they would touch it).
            let bounds = outline.px_bounds();
            let gap = 0.06 * size;
            glyph.position.x += (base.min.x + base.max.x - bounds.min.x - bounds.max.x) / 2.0;
            glyph.position.y += (base.min.y - gap - bounds.max.y).min(0.0);
            match font.outline_glyph(glyph) {
                Some(moved) => outline = moved,
                None => continue,
            }
        } else {
            base = Some(outline.px_bounds());
        }
        let bounds = outline.px_bounds();
        // The baseline where plotters puts it (half the size below the layout's top).
        let (x0, y0) = (bounds.min.x as i32, (size / 2.0 + bounds.min.y) as i32);
        let mut coverage = Vec::new();
        outline.draw(|x, y, a| coverage.push((x as i32, y as i32, a)));
        for (x, y, a) in coverage {
            let (x, y) = rotation.transform(x0 + x + dx - min_x, y0 + y + dy - min_y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                let shade = plotters_backend::BackendColor {
                    alpha: color.alpha * f64::from(a),
                    rgb: color.rgb,
                };
                backend.draw_pixel((x, y), shade)?;
            }
        }
    }
    Ok(())
}

/// Combining diacritical marks (U+0300–U+036F): drawn over the letter before them.
fn is_combining_mark(c: char) -> bool {
    ('\u{300}'..='\u{36f}').contains(&c)
}

/// Mode shapes against station, one panel per mode, as the memorandum's Appendices B
/// and D draw them: the main line solid, branch springs in another colour.
pub fn mode_shapes(
    model: &Model,
    modes: &Modes,
    selected: &[usize],
    path: &Path,
) -> Result<(), PlotError> {
    let on_line = super::main_line(model);
    let stations: Vec<f64> = model.joints.iter().map(|j| j.station).collect();
    let (x_min, x_max) = padded_range(stations.iter().copied());
    let station_label = format!("station, {}", model.units.station.label());
    draw_panels(path, selected.len(), |panel, area| {
        let r = selected[panel];
        let shape: Vec<f64> = (0..model.len()).map(|j| modes.component(r, j)).collect();
        let (y_min, y_max) = padded_range(shape.iter().copied());
        let title = match modes.elastic_index(r) {
            Some(e) => format!("mode {e}: {:.2} Hz", modes.frequency_hz[r]),
            None => "rigid-body mode: 0 Hz".to_string(),
        };
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(x_min..x_max, y_min..y_max)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(station_label.as_str())
            .y_desc("φ (unit generalized mass)")
            .y_label_formatter(&|v| tick_label(*v, y_max - y_min))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x_min, 0.0), (x_max, 0.0)],
                BLACK.mix(0.3),
            )))
            .map_err(|e| e.to_string())?;
        for (s, spring) in model.springs.iter().enumerate() {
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
            .points
            .values()
            .filter_map(|&id| model.joint_index(id));
        chart
            .draw_series(named.map(|j| {
                Text::new(
                    model.joints[j].id.to_string(),
                    (stations[j], shape[j]),
                    ("sans-serif", 12).into_font().color(&BLACK),
                )
            }))
            .map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// A tick label in scientific notation, with round-off around zero shown as 0.
pub(crate) fn tick_label(value: f64, span: f64) -> String {
    if value.abs() < 1e-9 * span {
        "0".to_string()
    } else {
        format!("{value:.1e}")
    }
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

const PALETTE: [RGBColor; 4] = [
    MAIN_LINE,
    BRANCH,
    RGBColor(40, 150, 60),
    RGBColor(150, 40, 150),
];

/// Time histories, one panel each, two panels per row (SVG or PNG by extension).
pub fn plot_time_panels(path: &Path, panels: &[TimePanel<'_>]) -> Result<(), PlotError> {
    draw_panels(path, panels.len(), |index, area| {
        draw_time_panel(&panels[index], area)
    })
}

fn draw_time_panel(
    panel: &TimePanel<'_>,
    area: &DrawingArea<DynBackend<'_>, Shift>,
) -> Result<(), String> {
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
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(t_min..t_max, y_min..y_max)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc(&panel.y_label)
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
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    color.mix(0.2).filled(),
                )))
                .map_err(|e| e.to_string())?;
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
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| e.to_string())
}

/// A label for a log axis: the value at 1, 2 and 5 × 10ᵏ, nothing between them (the
/// log scale puts a tick at every minor step, whose labels would overlap).
pub(crate) fn log_tick_label(value: f64) -> String {
    if !(value.is_finite() && value > 0.0) {
        return String::new();
    }
    let decade = 10f64.powf(value.log10().floor());
    let mantissa = value / decade;
    let nice = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .any(|m| (mantissa - m).abs() < 1e-6 * m);
    if !nice {
        String::new()
    } else if (1e-3..1e5).contains(&value) {
        format!("{}", (value * 1e6).round() / 1e6)
    } else {
        format!("{value:.0e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark pixels of `text` drawn at 64 px on a white bitmap, as (x, y).
    fn ink(text: &str) -> Vec<(u32, u32)> {
        let (w, h) = (160u32, 160u32);
        let mut buffer = vec![255u8; (w * h * 3) as usize];
        {
            let backend = DynBackend::Bitmap(BitMapBackend::with_buffer(&mut buffer, (w, h)));
            let root = backend.into_drawing_area();
            assert!(register_fonts());
            let style = ("sans-serif", 64).into_font().color(&BLACK);
            root.draw_text(text, &style, (20, 60)).unwrap();
            root.present().unwrap();
        }
        let mut dark = Vec::new();
        for y in 0..h {
            for x in 0..w {
                if buffer[((y * w + x) * 3) as usize] < 128 {
                    dark.push((x, y));
                }
            }
        }
        dark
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
}
