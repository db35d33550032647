//! The qualification stages as they run on data from anywhere, and the tables they
//! read and write: `beco envelope`, `beco spec` and `beco transient`, which `qualify`
//! chains on its flights.
//!
//! - **SRS tables** (`srs.csv`, the input of `envelope`): `frequency_hz`, then one
//!   column per flight, `srs_NAME_UNIT` (columns of other names are ignored when any
//!   `srs_` column is present; otherwise every column is a flight); or a universal
//!   file's shock response spectra ([`crate::flight::uff`]).
//! - **Envelope tables** (`envelope.csv`, the output of `envelope` and the input of
//!   `spec`): `frequency_hz`, the flights' `srs_NAME_UNIT`, `maximum_UNIT`,
//!   `envelope_UNIT` and `level_UNIT` (envelope plus margin, what the spec covers). A
//!   table with no `level_` column is read by its `envelope_` column, or its only one.
//! - **Breakpoint tables** (`breakpoints.csv`, the output of `spec` and the input of
//!   `transient`): `frequency_hz`, `level_UNIT`, and `slope_db_per_octave` (to the next
//!   breakpoint; ignored on reading), so a spec typed in by hand is two columns.
//!
//! `UNIT` is a column-name unit (`rad_s2`, `g`, `m_s2`, `in_s2`, `ft_s2`); a table
//! without one is read and written without a unit. Numbers are written in full
//! precision (`{:?}`), so a stage run on another stage's table reproduces what the chain
//! computed, to the last bit.

use super::PipelineError;
use crate::flight::uff::{self, Axis, Function, DATA_ACCELERATION, DIRECTION_ROLL};
use crate::flight::FlightError;
use crate::io::csv::{self, Reader};
use crate::schema;
use crate::shock::{
    band_frequencies, synthesize, Breakpoint, Envelope, LogLogLine, ShockError, Synthesis,
    SynthesisOptions,
};
use std::path::{Path, PathBuf};

/// Column-name units the tables know, with their display and ASCII forms and those of
/// their first and second integrals.
/// (column suffix, display, ASCII, velocity [column, display], displacement [...]).
type UnitNames = (
    &'static str,
    &'static str,
    &'static str,
    [&'static str; 2],
    [&'static str; 2],
);

const UNITS: [UnitNames; 5] = [
    (
        "rad_s2",
        "rad/s²",
        "rad/s^2",
        ["rad_s", "rad/s"],
        ["rad", "rad"],
    ),
    ("m_s2", "m/s²", "m/s^2", ["m_s", "m/s"], ["m", "m"]),
    ("in_s2", "in/s²", "in/s^2", ["in_s", "in/s"], ["in", "in"]),
    ("ft_s2", "ft/s²", "ft/s^2", ["ft_s", "ft/s"], ["ft", "ft"]),
    ("g", "g", "g", ["g_s", "g·s"], ["g_s2", "g·s²"]),
];

/// The unit of a level column, as its name spells it (`rad_s2`), or none.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LevelUnit(Option<usize>);

impl LevelUnit {
    /// rad/s², the unit of a joint's angular acceleration.
    pub fn rad_s2() -> LevelUnit {
        LevelUnit(Some(0))
    }

    /// The unit a column name ends in, and the name without it.
    pub fn split(column: &str) -> (&str, LevelUnit) {
        for (i, unit) in UNITS.iter().enumerate() {
            if let Some(stem) = column.strip_suffix(unit.0) {
                if let Some(stem) = stem.strip_suffix('_') {
                    return (stem, LevelUnit(Some(i)));
                }
            }
        }
        (column, LevelUnit(None))
    }

    /// From a universal file's units label (`rad/s^2`, `g`).
    pub fn from_label(label: Option<&str>) -> LevelUnit {
        LevelUnit(label.and_then(|l| UNITS.iter().position(|u| u.2 == l || u.1 == l)))
    }

    /// `stem_UNIT`, or `stem` without a unit.
    pub fn column(&self, stem: &str) -> String {
        match self.0 {
            Some(i) => format!("{stem}_{}", UNITS[i].0),
            None => stem.to_string(),
        }
    }

    /// For plots and reports: `rad/s²`.
    pub fn display(&self) -> &'static str {
        self.0.map_or("(unit not given)", |i| UNITS[i].1)
    }

    /// For MCAP and universal files: `rad/s^2`.
    pub fn ascii(&self) -> &'static str {
        self.0.map_or("NONE", |i| UNITS[i].2)
    }

    /// The column-name unit and display unit of velocity (`integral` 0) and
    /// displacement (1): `rad_s`, `rad/s`.
    pub fn integral(&self, integral: usize) -> Option<(&'static str, &'static str)> {
        self.0.map(|i| {
            let u = if integral == 0 {
                UNITS[i].3
            } else {
                UNITS[i].4
            };
            (u[0], u[1])
        })
    }
}

/// Spectra at the same frequencies: one per flight, named.
#[derive(Debug, Clone, PartialEq)]
pub struct SpectrumTable {
    pub frequency_hz: Vec<f64>,
    pub names: Vec<String>,
    pub spectra: Vec<Vec<f64>>,
    pub unit: LevelUnit,
}

/// A CSV table: header and rows of numbers.
struct Csv {
    header: Vec<String>,
    columns: Vec<Vec<f64>>,
}

fn malformed(
    path: &Path,
    place: impl Into<String>,
    problem: impl std::fmt::Display,
) -> PipelineError {
    PipelineError::Flight(FlightError::Malformed {
        file: path.display().to_string(),
        place: place.into(),
        problem: problem.to_string(),
    })
}

/// Reads a CSV of numbers whose first column is `first` (blank lines and `#` lines
/// skipped); only the columns `wanted` accepts are read (the others may hold anything),
/// and only those are in the result, `first` always among them.
fn read_csv(path: &Path, first: &str, wanted: &dyn Fn(&str) -> bool) -> Result<Csv, PipelineError> {
    let file = std::fs::File::open(path).map_err(|e| PipelineError::io(path, e))?;
    let mut rows = Reader::new(std::io::BufReader::new(file)).skip_comments();
    let read = |e| PipelineError::io(path, e);
    let header = rows.next_row().map_err(read)?.ok_or_else(|| {
        malformed(
            path,
            "line 1",
            format!("empty: expected a header `{first},...`"),
        )
    })?;
    let all: Vec<String> = header.iter().map(String::from).collect();
    if all[0] != first || all.len() < 2 {
        return Err(malformed(
            path,
            format!("line {}", header.line),
            format!(
                "header `{}`: expected `{first}` then one or more columns",
                all.join(",")
            ),
        ));
    }
    let keep: Vec<usize> = (0..all.len())
        .filter(|&i| i == 0 || wanted(&all[i]))
        .collect();
    let mut columns = vec![Vec::new(); keep.len()];
    while let Some(row) = rows.next_row().map_err(read)? {
        if row.len() != all.len() {
            return Err(malformed(
                path,
                format!("line {}", row.line),
                format!("{} cells, the header has {}", row.len(), all.len()),
            ));
        }
        for (column, &i) in columns.iter_mut().zip(&keep) {
            let cell = row.get(i).unwrap_or_default();
            let value = cell.parse::<f64>().map_err(|_| {
                malformed(
                    path,
                    format!("line {}, column {}", row.line, all[i]),
                    format!("`{cell}` is not a number"),
                )
            })?;
            column.push(value);
        }
    }
    if columns[0].is_empty() {
        return Err(malformed(path, "table", "no rows"));
    }
    Ok(Csv {
        header: keep.iter().map(|&i| all[i].clone()).collect(),
        columns,
    })
}

/// Reads the flights' spectra from SRS tables or universal files (see the module
/// docs); every file must have the same frequencies.
pub fn read_spectrum_tables(paths: &[PathBuf]) -> Result<SpectrumTable, PipelineError> {
    let mut table: Option<SpectrumTable> = None;
    for path in paths {
        let next = read_spectrum_table(path)?;
        match &mut table {
            None => table = Some(next),
            Some(t) => {
                let same = t.frequency_hz.len() == next.frequency_hz.len()
                    && t.frequency_hz
                        .iter()
                        .zip(&next.frequency_hz)
                        .all(|(a, b)| (a / b - 1.0).abs() <= 1e-9);
                if !same {
                    return Err(malformed(
                        path,
                        "frequency_hz",
                        format!(
                            "{} frequencies from {} to {} Hz; {} has {} from {} to {} Hz: spectra must share their frequencies",
                            next.frequency_hz.len(), next.frequency_hz[0], next.frequency_hz[next.frequency_hz.len() - 1],
                            paths[0].display(), t.frequency_hz.len(), t.frequency_hz[0], t.frequency_hz[t.frequency_hz.len() - 1]
                        ),
                    ));
                }
                if t.unit != next.unit {
                    return Err(malformed(
                        path,
                        "units",
                        format!(
                            "spectra in {}, {} has {}",
                            next.unit.display(),
                            paths[0].display(),
                            t.unit.display()
                        ),
                    ));
                }
                t.names.extend(next.names);
                t.spectra.extend(next.spectra);
            }
        }
    }
    table.ok_or(PipelineError::Shock(ShockError::TooFewFlights {
        count: 0,
        needed: 1,
    }))
}

fn read_spectrum_table(path: &Path) -> Result<SpectrumTable, PipelineError> {
    if crate::flight::RecordFormat::from_path(path) == Some(crate::flight::RecordFormat::Uff) {
        let spectra = uff::read_spectra(path)?;
        let first = &spectra[0];
        if let Some(other) = spectra
            .iter()
            .find(|s| s.frequency_hz != first.frequency_hz)
        {
            return Err(malformed(
                path,
                "datasets",
                format!(
                    "spectra `{}` and `{}` have different frequencies",
                    first.name, other.name
                ),
            ));
        }
        return Ok(SpectrumTable {
            frequency_hz: first.frequency_hz.clone(),
            names: spectra
                .iter()
                .map(|s| {
                    LevelUnit::split(&s.name)
                        .0
                        .trim_start_matches("srs_")
                        .to_string()
                })
                .collect(),
            unit: LevelUnit::from_label(first.unit.as_deref()),
            spectra: spectra.into_iter().map(|s| s.values).collect(),
        });
    }
    let csv = read_csv(path, schema::FREQUENCY_COLUMN, &|_| true)?;
    let any_srs = csv.header.iter().any(|h| h.starts_with("srs_"));
    let mut table = SpectrumTable {
        frequency_hz: csv.columns[0].clone(),
        names: Vec::new(),
        spectra: Vec::new(),
        unit: LevelUnit::default(),
    };
    let mut units = Vec::new();
    for (name, column) in csv.header.iter().zip(&csv.columns).skip(1) {
        if any_srs && !name.starts_with("srs_") {
            continue;
        }
        let (stem, unit) = LevelUnit::split(name);
        table
            .names
            .push(stem.trim_start_matches("srs_").to_string());
        table.spectra.push(column.clone());
        units.push((name, unit));
    }
    if let Some((name, unit)) = units.iter().find(|(_, u)| *u != units[0].1) {
        return Err(malformed(
            path,
            "header",
            format!(
                "column {name} is in {}, {} in {}",
                unit.display(),
                units[0].0,
                units[0].1.display()
            ),
        ));
    }
    table.unit = units[0].1.clone();
    Ok(table)
}

fn write_text(path: &Path, text: &str) -> Result<(), PipelineError> {
    Ok(crate::io::write_bytes(path, text.as_bytes())?)
}

/// Writes the flights' spectra as an SRS table (`srs.csv`).
pub fn write_spectrum_table(path: &Path, table: &SpectrumTable) -> Result<(), PipelineError> {
    let columns: Vec<(String, &[f64])> = table
        .names
        .iter()
        .zip(&table.spectra)
        .map(|(n, s)| (table.unit.column(&schema::spectrum(n)), s.as_slice()))
        .collect();
    write_text(
        path,
        &csv::table(schema::FREQUENCY_COLUMN, &table.frequency_hz, &columns),
    )
}

/// Writes an envelope table (`envelope.csv`): the flights, maximum, envelope, level.
pub fn write_envelope_table(
    path: &Path,
    flights: &SpectrumTable,
    envelope: &Envelope,
) -> Result<(), PipelineError> {
    let unit = &flights.unit;
    let mut columns: Vec<(String, &[f64])> = flights
        .names
        .iter()
        .zip(&flights.spectra)
        .map(|(n, s)| (unit.column(&schema::spectrum(n)), s.as_slice()))
        .collect();
    columns.extend([
        (unit.column("maximum"), envelope.maximum.as_slice()),
        (unit.column("envelope"), envelope.envelope.as_slice()),
        (unit.column("level"), envelope.level.as_slice()),
    ]);
    write_text(
        path,
        &csv::table(schema::FREQUENCY_COLUMN, &envelope.frequency_hz, &columns),
    )
}

/// The level a spec must cover, from an envelope table (see the module docs).
pub fn read_envelope_level(path: &Path) -> Result<(Vec<f64>, Vec<f64>, LevelUnit), PipelineError> {
    let csv = read_csv(path, schema::FREQUENCY_COLUMN, &|_| true)?;
    let find = |stem: &str| {
        csv.header
            .iter()
            .position(|h| LevelUnit::split(h).0 == stem)
    };
    let index = find("level")
        .or_else(|| find("envelope"))
        .or_else(|| (csv.header.len() == 2).then_some(1))
        .ok_or_else(|| {
            malformed(
                path,
                "header",
                format!(
                    "no `level_UNIT` or `envelope_UNIT` column among {}; give the envelope (with its margin) as `level_UNIT`",
                    csv.header[1..].join(", ")
                ),
            )
        })?;
    let unit = LevelUnit::split(&csv.header[index]).1;
    Ok((csv.columns[0].clone(), csv.columns[index].clone(), unit))
}

/// Writes a breakpoint table (`breakpoints.csv`).
pub fn write_breakpoints(
    path: &Path,
    line: &LogLogLine,
    unit: &LevelUnit,
) -> Result<(), PipelineError> {
    let slopes = line.slopes_db_per_octave();
    let mut writer = csv::Writer::new([
        "frequency_hz",
        unit.column("level").as_str(),
        "slope_db_per_octave",
    ]);
    for (i, b) in line.breakpoints.iter().enumerate() {
        writer
            .number(b.frequency_hz)
            .number(b.level)
            .optional(slopes.get(i).copied())
            .end_row();
    }
    write_text(path, &writer.finish())
}

/// Reads a breakpoint table: `frequency_hz`, `level_UNIT` (any other column ignored).
pub fn read_breakpoints(path: &Path) -> Result<(LogLogLine, LevelUnit), PipelineError> {
    let csv = read_csv(path, schema::FREQUENCY_COLUMN, &|h| {
        LevelUnit::split(h).0 == "level"
    })?;
    if csv.header.len() != 2 {
        return Err(malformed(
            path,
            "header",
            "expected `frequency_hz` and one `level_UNIT` column (`level_g`, `level_rad_s2`, ...)",
        ));
    }
    let unit = LevelUnit::split(&csv.header[1]).1;
    let breakpoints = csv.columns[0]
        .iter()
        .zip(&csv.columns[1])
        .map(|(&frequency_hz, &level)| Breakpoint {
            frequency_hz,
            level,
        })
        .collect();
    let line =
        LogLogLine::from_breakpoints(breakpoints).map_err(|e| malformed(path, "breakpoints", e))?;
    Ok((line, unit))
}

/// The frequencies a test transient is synthesized at: 1/`octave` octave across the
/// spec's band, ending on its last breakpoint.
pub fn transient_frequencies(line: &LogLogLine, octave: u32) -> Result<Vec<f64>, ShockError> {
    let (fmin, fmax) = line.band_hz();
    band_frequencies(fmin, fmax, octave)
}

/// The test transient of a straight-line spec: synthesized at
/// [`transient_frequencies`] to the line's levels there.
pub fn test_transient(
    line: &LogLogLine,
    octave: u32,
    options: &SynthesisOptions,
) -> Result<Synthesis, ShockError> {
    let frequency_hz = transient_frequencies(line, octave)?;
    let levels: Vec<f64> = frequency_hz.iter().map(|&f| line.eval(f)).collect();
    synthesize(&frequency_hz, &levels, options)
}

/// A transient's histories as written: acceleration, velocity and displacement, with
/// column names, MCAP topics and units.
pub fn transient_columns(transient: &Synthesis, unit: &LevelUnit) -> Vec<super::report::Column> {
    let (velocity, displacement) = (unit.integral(0), unit.integral(1));
    let column =
        |csv_name: String, topic: &str, unit: &'static str, values: &[f64]| super::report::Column {
            csv_name,
            topic: topic.into(),
            unit,
            values: values.to_vec(),
        };
    vec![
        column(
            unit.column("accel"),
            "/test/theta_ddot",
            unit.ascii(),
            &transient.accel,
        ),
        column(
            velocity.map_or("velocity".into(), |(c, _)| format!("velocity_{c}")),
            "/test/theta_dot",
            velocity.map_or("NONE", |(_, d)| d),
            &transient.velocity,
        ),
        column(
            displacement.map_or("displacement".into(), |(c, _)| format!("displacement_{c}")),
            "/test/theta",
            displacement.map_or("NONE", |(_, d)| d),
            &transient.displacement,
        ),
    ]
}

/// The transient as dataset 58 time responses at `node` (rotation about the roll axis).
pub fn transient_functions(
    transient: &Synthesis,
    unit: &LevelUnit,
    node: i64,
    name: &str,
) -> Vec<Function> {
    let data_types = [
        DATA_ACCELERATION,
        uff::DATA_VELOCITY,
        uff::DATA_DISPLACEMENT,
    ];
    transient_columns(transient, unit)
        .into_iter()
        .zip(data_types)
        .map(|(c, data_type)| {
            Function::time_response(
                &c.csv_name,
                Axis::new(data_type, &c.csv_name, c.unit),
                0.0,
                transient.dt_s,
                c.values,
            )
            .at(node, DIRECTION_ROLL)
            .with_load_case_name(name)
        })
        .collect()
}

/// Spectra as dataset 58 shock response spectra at `node`.
pub fn spectrum_functions(
    frequency_hz: &[f64],
    columns: &[(String, &[f64])],
    unit: &LevelUnit,
    node: i64,
    q: f64,
) -> Vec<Function> {
    columns
        .iter()
        .map(|(name, values)| {
            let mut f = Function::shock_spectrum(
                name,
                Axis::new(DATA_ACCELERATION, name, unit.ascii()),
                frequency_hz,
                values.to_vec(),
            )
            .at(node, DIRECTION_ROLL);
            f.id_lines[1] = format!(
                "beco {}: maximax absolute-acceleration SRS, Q = {q}",
                env!("CARGO_PKG_VERSION")
            );
            f
        })
        .collect()
}

/// How [`write_transient_files`] writes a transient.
pub struct TransientFiles<'a> {
    pub unit: LevelUnit,
    /// The figure's format, or none.
    pub plots: crate::plot::PlotFormat,
    /// Universal file as 58b rather than ASCII 58.
    pub binary_uff: bool,
    /// The response node of the universal file (the field joint).
    pub node: i64,
    /// ID line 4 of the universal file and the MCAP flight event.
    pub name: &'a str,
}

/// `transient.csv`, `.mcap`, `.uff` and the plot, and `transient.fourier.csv`, under
/// `dir`; returns the files written.
pub fn write_transient_files(
    dir: &Path,
    transient: &Synthesis,
    files: &TransientFiles,
) -> Result<Vec<PathBuf>, PipelineError> {
    use crate::plot::{plot_time_panels, TimePanel, Trace};
    let n = transient.accel.len();
    let times_ns: Vec<i64> = (0..n)
        .map(|k| (k as f64 * transient.dt_s * 1e9).round() as i64)
        .collect();
    let columns = transient_columns(transient, &files.unit);
    let [csv, mcap, uff_path, fourier] = [
        "transient.csv",
        "transient.mcap",
        "transient.uff",
        "transient.fourier.csv",
    ]
    .map(|name| dir.join(name));
    super::report::write_columns_csv(&csv, &times_ns, &columns)?;
    let metadata = crate::flight::FlightMetadata {
        event: Some(files.name.into()),
        ..Default::default()
    };
    super::report::write_columns_mcap(&mcap, &times_ns, &columns, None, &metadata)?;
    let encoding = if files.binary_uff {
        uff::Encoding::Binary
    } else {
        uff::Encoding::Ascii
    };
    let functions = transient_functions(transient, &files.unit, files.node, files.name);
    uff::write_uff(&uff_path, &functions, encoding)?;
    let times: Vec<f64> = (0..n).map(|k| k as f64 * transient.dt_s).collect();
    let velocity = files.unit.integral(0).map_or("", |(_, d)| d);
    let displacement = files.unit.integral(1).map_or("", |(_, d)| d);
    fn panel<'a>(title: &str, y_label: &str, times: &'a [f64], values: &'a [f64]) -> TimePanel<'a> {
        TimePanel {
            title: title.into(),
            y_label: y_label.into(),
            traces: vec![Trace::new(title, times, values)],
        }
    }
    let panels = [
        panel(
            "test transient: acceleration",
            files.unit.display(),
            &times,
            &transient.accel,
        ),
        panel("velocity", velocity, &times, &transient.velocity),
        panel(
            "displacement",
            displacement,
            &times,
            &transient.displacement,
        ),
    ];
    let mut written = vec![csv, mcap, uff_path];
    if let Some(extension) = files.plots.extension() {
        let plot = dir.join(format!("transient.{extension}"));
        plot_time_panels(files.plots.figure(&plot), &panels)?;
        written.push(plot);
    }
    super::report::write_fourier(
        &fourier,
        transient.dt_s,
        &[(files.unit.column("accel"), &transient.accel)],
    )?;
    written.push(fourier);
    Ok(written)
}

/// A sort key that puts flights in flight order: runs of digits and Roman numerals
/// (`Ranger VI`, `ranger_ix`) compare as numbers, the rest as text.
pub fn flight_order_key(name: &str) -> Vec<(String, u64)> {
    name.split(|c: char| !c.is_alphanumeric())
        .filter(|t| !t.is_empty())
        .map(|token| {
            if let Ok(n) = token.parse::<u64>() {
                (String::new(), n)
            } else if let Some(n) = roman(token) {
                (String::new(), n)
            } else {
                (token.to_lowercase(), 0)
            }
        })
        .collect()
}

/// The value of a Roman numeral (either case), or `None`.
fn roman(token: &str) -> Option<u64> {
    let digit = |c: char| match c.to_ascii_uppercase() {
        'I' => Some(1),
        'V' => Some(5),
        'X' => Some(10),
        'L' => Some(50),
        'C' => Some(100),
        'D' => Some(500),
        'M' => Some(1000),
        _ => None,
    };
    let values: Option<Vec<u64>> = token.chars().map(digit).collect();
    let values = values?;
    let total = values.iter().enumerate().fold(0i64, |sum, (i, &v)| {
        if values.get(i + 1).is_some_and(|&next| next > v) {
            sum - v as i64
        } else {
            sum + v as i64
        }
    });
    u64::try_from(total).ok().filter(|t| *t > 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flights_sort_in_flight_order() {
        let mut names = vec!["ranger_ix", "ranger_vi", "Ranger VIII", "ranger_vii"];
        names.sort_by_key(|n| flight_order_key(n));
        assert_eq!(
            names,
            ["ranger_vi", "ranger_vii", "Ranger VIII", "ranger_ix"]
        );
        assert_eq!(roman("XIV"), Some(14));
        assert_eq!(roman("via"), None);
    }

    #[test]
    fn units_split_from_column_names() {
        assert_eq!(LevelUnit::split("srs_ranger_vi_rad_s2").0, "srs_ranger_vi");
        assert_eq!(LevelUnit::split("level_g").1.display(), "g");
        assert_eq!(LevelUnit::split("level").1, LevelUnit::default());
        assert_eq!(LevelUnit::rad_s2().column("accel"), "accel_rad_s2");
    }
}
