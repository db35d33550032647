//! Plots (SVG or PNG, by the file's extension), written atomically. Every figure is
//! drawn once as SVG with `plotters` (text measured with `ab_glyph`); a PNG is that SVG
//! rasterized by `resvg` at the [`FigureFile`]'s resolution (default
//! [`FigureFile::DEFAULT_DPI`], a full-width figure 1750 px wide), its text shaped
//! with DejaVu Sans embedded in the binary: no system fonts or libraries, and the two
//! formats look alike.
//!
//! Plotting is the cargo feature `plot` (on by default). Without it every function here
//! returns [`PlotError::Disabled`], and the crate does not depend on `plotters`.

#[cfg(feature = "plot")]
mod figures;
#[cfg(feature = "plot")]
mod identify;
mod placement;
#[cfg(feature = "plot")]
mod response;
#[cfg(feature = "plot")]
mod shock;

#[cfg(feature = "plot")]
pub use figures::{mode_shapes, plot_time_panels};
#[cfg(feature = "plot")]
pub use identify::plot_identification;
pub use placement::plot_placement;
#[cfg(feature = "plot")]
pub use response::{plot_frf, plot_time_histories};
#[cfg(feature = "plot")]
pub use shock::{plot_spec, plot_srs};

#[cfg(not(feature = "plot"))]
pub use disabled::{
    mode_shapes, plot_frf, plot_identification, plot_placement, plot_spec, plot_srs,
    plot_time_histories, plot_time_panels,
};

use crate::model::Model;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Where a figure goes and, for a PNG, at what resolution. The format is the file's
/// extension (`.svg` or `.png`). Figures are laid out in SVG pixels (1/96 inch, the CSS
/// pixel); a PNG has `dpi / 96` pixels per SVG pixel.
#[derive(Debug, Clone, Copy)]
pub struct FigureFile<'a> {
    path: &'a Path,
    dpi: u32,
}

impl<'a> FigureFile<'a> {
    /// PNG resolution unless told otherwise: a full-width figure (1120 SVG pixels) is
    /// 1750 px wide, a two-column print at 150 dpi.
    pub const DEFAULT_DPI: u32 = 150;
    /// The resolutions accepted: enough for a thumbnail, bounded so that a figure's
    /// pixels stay under ~130 MB.
    pub const DPI_RANGE: std::ops::RangeInclusive<u32> = 24..=600;

    pub fn new(path: &'a Path) -> Self {
        FigureFile {
            path,
            dpi: Self::DEFAULT_DPI,
        }
    }

    /// The same file at `dpi` (clamped to [`Self::DPI_RANGE`]; the CLI refuses others).
    pub fn with_dpi(self, dpi: u32) -> Self {
        FigureFile {
            dpi: dpi.clamp(*Self::DPI_RANGE.start(), *Self::DPI_RANGE.end()),
            ..self
        }
    }

    pub fn path(&self) -> &'a Path {
        self.path
    }

    pub fn dpi(&self) -> u32 {
        self.dpi
    }
}

impl<'a> From<&'a Path> for FigureFile<'a> {
    fn from(path: &'a Path) -> Self {
        FigureFile::new(path)
    }
}

impl<'a> From<&'a PathBuf> for FigureFile<'a> {
    fn from(path: &'a PathBuf) -> Self {
        FigureFile::new(path)
    }
}

/// Errors of plotting.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{path}: plots are written as .svg or .png, not `{extension}`")]
    Format { path: String, extension: String },
    #[error("{path}: cannot draw the plot: {message}")]
    Draw { path: String, message: String },
    #[error(transparent)]
    Output(#[from] crate::io::OutputError),
    #[error("{path}: beco was built without the `plot` feature")]
    Disabled { path: String },
}

/// Which figures a run draws: SVG, PNG (at a resolution), or none (headless runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlotFormat {
    #[default]
    Svg,
    Png {
        dpi: u32,
    },
    None,
}

impl PlotFormat {
    /// The file extension of the figures, `None` when none are drawn.
    pub fn extension(self) -> Option<&'static str> {
        match self {
            PlotFormat::Svg => Some("svg"),
            PlotFormat::Png { .. } => Some("png"),
            PlotFormat::None => None,
        }
    }

    /// The same format with PNGs at `dpi` (SVG and none are unchanged).
    pub fn with_dpi(self, dpi: u32) -> Self {
        match self {
            PlotFormat::Png { .. } => PlotFormat::Png { dpi },
            other => other,
        }
    }

    /// The figure at `path` in this format's resolution.
    pub fn figure(self, path: &Path) -> FigureFile<'_> {
        match self {
            PlotFormat::Png { dpi } => FigureFile::new(path).with_dpi(dpi),
            _ => FigureFile::new(path),
        }
    }
}

impl std::str::FromStr for PlotFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "svg" => Ok(PlotFormat::Svg),
            "png" => Ok(PlotFormat::Png {
                dpi: FigureFile::DEFAULT_DPI,
            }),
            "none" => Ok(PlotFormat::None),
            other => Err(format!("`{other}`: plots are svg, png or none")),
        }
    }
}

impl std::fmt::Display for PlotFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.extension().unwrap_or("none"))
    }
}

/// One line of a [`TimePanel`]: values against times, with an optional ±band drawn as a
/// shaded area around it.
pub struct Trace<'a> {
    pub label: String,
    pub times_s: &'a [f64],
    pub values: &'a [f64],
    /// Half-width of the band at each sample (a 1σ band, say).
    pub band: Option<&'a [f64]>,
}

impl<'a> Trace<'a> {
    /// A trace without a band, of the samples that both slices have.
    pub fn new(label: &str, times_s: &'a [f64], values: &'a [f64]) -> Trace<'a> {
        let n = times_s.len().min(values.len());
        Trace {
            label: label.to_string(),
            times_s: &times_s[..n],
            values: &values[..n],
            band: None,
        }
    }
}

/// A panel of traces against time, with a legend.
pub struct TimePanel<'a> {
    pub title: String,
    pub y_label: String,
    pub traces: Vec<Trace<'a>>,
}

/// What a specification plot shows besides the spec: the flights' SRS, the tolerance
/// band about the spec line, and optionally the synthesized transient's SRS (at the
/// spec's frequencies).
#[derive(Debug, Clone, Copy)]
pub struct SpecPlot<'a> {
    /// Name and maximax SRS of each flight, at the spec's frequencies.
    pub flights: &'a [(String, Vec<f64>)],
    /// Tolerance band about the spec line, dB: (low, high), e.g. (−1.5, 3).
    pub band_db: (f64, f64),
    pub synthesized: Option<&'a [f64]>,
    /// Axis label with the unit.
    pub y_label: &'a str,
}

/// A point of the [`plot_placement`] figure: a candidate's station, its predicted error
/// and, from a Monte Carlo, the P5–P95 of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacementPoint {
    pub station: f64,
    /// 0 on the main line, else the branch: each is drawn as its own line.
    pub branch: usize,
    pub error: f64,
    pub spread: Option<(f64, f64)>,
}

/// The flown sensors in the [`plot_placement`] figure.
#[derive(Debug, Clone, PartialEq)]
pub struct FlownSensors {
    pub label: String,
    pub stations: Vec<f64>,
    pub error: f64,
}

/// What the sensor-placement figure shows.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacementFigure<'a> {
    pub title: &'a str,
    pub station_label: String,
    pub accelerometers: Vec<PlacementPoint>,
    pub strain_gauges: Vec<PlacementPoint>,
    /// (mode number, station) of every nodal point of the in-band modes.
    pub nodes: Vec<(usize, f64)>,
    pub flown: Option<FlownSensors>,
}

/// The springs of the model's main line: the longest chain of joints (a diameter of
/// the spring graph); every other spring belongs to a branch drawn off it.
pub fn main_line(model: &Model) -> Vec<bool> {
    let n = model.len();
    let mut neighbours = vec![Vec::new(); n];
    for (s, spring) in model.springs().iter().enumerate() {
        neighbours[spring.a].push((spring.b, s));
        neighbours[spring.b].push((spring.a, s));
    }
    let farthest = |start: usize| {
        let mut previous = vec![None; n];
        let mut seen = vec![false; n];
        let mut queue = VecDeque::from([start]);
        seen[start] = true;
        let mut last = start;
        while let Some(i) = queue.pop_front() {
            last = i;
            for &(j, s) in &neighbours[i] {
                if !seen[j] {
                    seen[j] = true;
                    previous[j] = Some((i, s));
                    queue.push_back(j);
                }
            }
        }
        (last, previous)
    };
    let (end, _) = farthest(0);
    let (other_end, previous) = farthest(end);
    let mut on_line = vec![false; model.springs().len()];
    let mut at = other_end;
    while let Some((from, s)) = previous[at] {
        on_line[s] = true;
        at = from;
    }
    on_line
}

#[cfg(not(feature = "plot"))]
mod disabled {
    //! The plot functions of a build without the `plot` feature: each says so.
    use super::{FigureFile, PlacementFigure, PlotError, SpecPlot, TimePanel};
    use crate::modal::Modes;
    use crate::model::Model;
    use crate::response::Response;
    use crate::shock::Specification;
    use faer::c64;

    fn disabled<'f>(figure: impl Into<FigureFile<'f>>) -> Result<(), PlotError> {
        Err(PlotError::Disabled {
            path: figure.into().path().display().to_string(),
        })
    }

    pub fn mode_shapes<'f>(
        _: &Model,
        _: &Modes,
        _: &[usize],
        figure: impl Into<FigureFile<'f>>,
    ) -> Result<(), PlotError> {
        disabled(figure)
    }
    pub fn plot_time_panels<'f>(
        figure: impl Into<FigureFile<'f>>,
        _: &[TimePanel<'_>],
    ) -> Result<(), PlotError> {
        disabled(figure)
    }
    pub fn plot_identification(
        _: &crate::signal::identify::Identification,
        _: &[crate::modal::pairing::PredictedMode],
        _: &crate::modal::pairing::Pairing,
        _: &str,
        path: &std::path::Path,
    ) -> Result<(), PlotError> {
        disabled(path)
    }
    pub fn plot_time_histories<'f>(
        _: &Model,
        _: &Response,
        _: &str,
        figure: impl Into<FigureFile<'f>>,
    ) -> Result<(), PlotError> {
        disabled(figure)
    }
    pub fn plot_frf<'f>(
        _: &[f64],
        _: &[c64],
        _: &str,
        _: &str,
        figure: impl Into<FigureFile<'f>>,
    ) -> Result<(), PlotError> {
        disabled(figure)
    }
    pub fn plot_srs<'f>(
        _: &[f64],
        _: &[(String, Vec<f64>)],
        _: &str,
        figure: impl Into<FigureFile<'f>>,
    ) -> Result<(), PlotError> {
        disabled(figure)
    }
    pub fn plot_spec<'f>(
        _: &Specification,
        _: &SpecPlot,
        figure: impl Into<FigureFile<'f>>,
    ) -> Result<(), PlotError> {
        disabled(figure)
    }
    pub fn plot_placement(
        _: &PlacementFigure<'_>,
        path: &std::path::Path,
    ) -> Result<(), PlotError> {
        disabled(path)
    }
}
