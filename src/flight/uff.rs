//! Universal File Format dataset 58 (function at nodal DOF), ASCII and binary (58b): the
//! lab's exchange format for time histories and spectra (shaker controllers, modal-test
//! suites, I-DEAS, LMS, pyuff).
//!
//! ## The format, as read and written here
//!
//! A file is a sequence of datasets, each between two lines `    -1` (I6). The line after
//! the opening one holds the dataset number (I6): `    58` for ASCII, or `    58b` followed
//! by the binary description `(I6,1A1,I6,I6,I12,I12,I6,I6,I12,I12)`: byte order (1 little
//! endian, 2 big endian), floating-point format (2 = IEEE 754; DEC and IBM formats are
//! refused), the number of ASCII lines that follow (11) and the number of data bytes.
//! Then the eleven header records of dataset 58:
//!
//! | record | format | content |
//! |---|---|---|
//! | 1–5 | 80A1 | ID lines (1: function description, 3: date, 4: load case name) |
//! | 6 | 2(I5,I10),2(1X,10A1,I10,I4) | function type, id, version, load case; response entity, node, direction; reference entity, node, direction |
//! | 7 | 3I10,3E13.5 | ordinate data type (2/4 real single/double, 5/6 complex single/double), number of values, abscissa spacing (1 even, 0 uneven), abscissa minimum, increment, z-axis value |
//! | 8–11 | I10,3I5,2(1X,20A1) | abscissa, ordinate, ordinate-denominator, z-axis characteristics: specific data type (17 time, 18 frequency, 12 acceleration, ...), length/force/temperature unit exponents, axis label, units label |
//!
//! Record 12 is the data: real even `Y…`, real uneven `X Y…`, complex even `Re Im…`,
//! complex uneven `X Re Im…`; in ASCII as `6E13.5` (single), `4E20.12` (double even),
//! `2(E13.5,E20.12)` (real double uneven), `E13.5,2E20.12` (complex double uneven); in
//! 58b as raw values of the ordinate's precision straight after the header's last line
//! feed, with the closing `    -1` straight after the last byte.
//!
//! ## Reading
//!
//! Fixed-width fields are read by column (a blank integer field is 0, a Fortran `D`
//! exponent is accepted); a data line that does not parse by column is read as
//! whitespace-separated numbers. Lines may end in CR LF. The data byte count of a 58b
//! header is checked against the count its record 7 implies; where they differ (pyuff
//! writes 8 bytes per point whatever the point holds), the implied count is used, and the
//! closing `    -1` must follow it. Uneven 58b data holds its abscissa in the ordinate's
//! precision (as pyuff and MATLAB's `readuff` write it), or in single precision before
//! double ordinates when the header's byte count says so. Datasets other than 58 are
//! skipped (and listed); a binary dataset other than 58b cannot be skipped safely and is
//! refused. Every count is checked against the bytes the file has before anything is
//! allocated.
//!
//! ## Writing
//!
//! Real ordinates, single or double precision, even or uneven abscissa, ASCII or 58b
//! (little endian, IEEE 754). Numbers are written with as many digits as their field
//! holds, a blank always before each (14 significant digits in E20.12 fields, 7 in
//! E13.5 ones; abscissa minimum and increment in record 7 to 7 digits), so fixed-width
//! and whitespace-splitting readers both read them. Strings are cut to their fields'
//! widths, non-ASCII characters replaced by `?`, and an empty ID line is written `NONE`.
//!
//! ## Records and spectra
//!
//! As a flight record ([`read_uff_record`]), every real function whose type is 1 (time
//! response) or whose abscissa is time (specific data type 17) is one channel, its
//! abscissa in seconds; other functions are listed as skipped. A channel is named by its
//! ID line 1 (the function description), or, where that is `NONE`, by its response node
//! and direction, `NODE:DIR` (`43:4`); [`ReadOptions::dataset_names`] renames them in file
//! order. The ordinate's units label is the channel's unit (`g` for accelerometers).
//! When every channel's ID line 4 (load case name) is the same and not `NONE`, it is
//! taken as the flight's name. As spectra ([`read_spectra`]), every real function of
//! type 24 (shock response spectrum), or of type 0 with a frequency abscissa, is one
//! spectrum, its abscissa in Hz.
//!
//! `beco` writes angular quantities at a joint as response node = joint id, direction
//! 4 (+X rotation, X the vehicle's roll axis), ID line 1 the quantity's column name
//! (`accel_rad_s2`, `srs_ranger_vi_rad_s2`), ID line 4 the flight or test name.

use super::{Channel, FlightError, FlightRecord, Problem, ProblemKind, ReadOptions, RecordFormat};
use std::io::{BufRead, Read};
use std::path::Path;

/// Function type 1: time response.
pub const FUNCTION_TIME_RESPONSE: i32 = 1;
/// Function type 24: shock response spectrum.
pub const FUNCTION_SHOCK_SPECTRUM: i32 = 24;
/// Function type 0: general or unknown.
pub const FUNCTION_GENERAL: i32 = 0;
/// Specific data type 17: time.
pub const DATA_TIME: i32 = 17;
/// Specific data type 18: frequency.
pub const DATA_FREQUENCY: i32 = 18;
/// Specific data type 12: acceleration.
pub const DATA_ACCELERATION: i32 = 12;
/// Specific data type 11: velocity.
pub const DATA_VELOCITY: i32 = 11;
/// Specific data type 8: displacement.
pub const DATA_DISPLACEMENT: i32 = 8;
/// Specific data type 13: excitation force (a torque at a rotational direction).
pub const DATA_EXCITATION_FORCE: i32 = 13;
/// Direction 4: +X rotation; `beco` takes X as the vehicle's roll axis.
pub const DIRECTION_ROLL: i32 = 4;

/// Longest line read; dataset 58 lines are 80 columns.
const MAX_LINE: u64 = 64 * 1024;
/// The line that opens and closes a dataset.
const DELIMITER: &str = "    -1";

/// ASCII dataset 58 or binary 58b.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Ascii,
    Binary,
}

/// Precision of the ordinate (and of a 58b abscissa).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    Single,
    Double,
}

/// A degree of freedom of record 6: entity name, node, direction (0 scalar, ±1..±3
/// translation, ±4..±6 rotation about X, Y, Z).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dof {
    pub entity: String,
    pub node: i64,
    pub direction: i32,
}

impl Default for Dof {
    fn default() -> Self {
        Dof {
            entity: "NONE".into(),
            node: 0,
            direction: 0,
        }
    }
}

/// Data characteristics of an axis (records 8 to 11).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Axis {
    pub data_type: i32,
    pub length_exponent: i32,
    pub force_exponent: i32,
    pub temperature_exponent: i32,
    pub label: String,
    pub units: String,
}

impl Axis {
    /// An axis of a specific data type with its label and units.
    pub fn new(data_type: i32, label: &str, units: &str) -> Axis {
        Axis {
            data_type,
            length_exponent: 0,
            force_exponent: 0,
            temperature_exponent: 0,
            label: label.into(),
            units: units.into(),
        }
    }

    /// An unused axis (records 10 and 11 when there is no denominator or z axis).
    pub fn unused() -> Axis {
        Axis::new(0, "NONE", "NONE")
    }

    /// The units label, unless it is `NONE` or blank.
    pub fn units_label(&self) -> Option<&str> {
        meaningful(&self.units)
    }
}

/// The abscissa: even (minimum and increment) or one value per point.
#[derive(Debug, Clone, PartialEq)]
pub enum Abscissa {
    Even { min: f64, increment: f64 },
    Uneven(Vec<f64>),
}

/// The ordinate values.
#[derive(Debug, Clone, PartialEq)]
pub enum Ordinate {
    Real(Vec<f64>),
    Complex(Vec<[f64; 2]>),
}

impl Ordinate {
    pub fn len(&self) -> usize {
        match self {
            Ordinate::Real(v) => v.len(),
            Ordinate::Complex(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One dataset 58: a function at a nodal DOF.
#[derive(Debug, Clone, PartialEq)]
pub struct Function {
    /// ID lines 1 to 5.
    pub id_lines: [String; 5],
    pub function_type: i32,
    pub function_id: i64,
    pub version: i64,
    pub load_case: i64,
    pub response: Dof,
    pub reference: Dof,
    pub precision: Precision,
    pub abscissa: Abscissa,
    pub ordinate: Ordinate,
    pub z_value: f64,
    pub abscissa_axis: Axis,
    pub ordinate_axis: Axis,
    pub denominator_axis: Axis,
    pub z_axis: Axis,
}

impl Function {
    /// A real time response (function type 1), sampled evenly from `start_s` every
    /// `dt_s`, in double precision.
    pub fn time_response(
        name: &str,
        ordinate_axis: Axis,
        start_s: f64,
        dt_s: f64,
        values: Vec<f64>,
    ) -> Function {
        Function {
            function_type: FUNCTION_TIME_RESPONSE,
            abscissa: Abscissa::Even {
                min: start_s,
                increment: dt_s,
            },
            abscissa_axis: Axis::new(DATA_TIME, "time", "s"),
            ..Function::real(name, ordinate_axis, values)
        }
    }

    /// A shock response spectrum (function type 24) at the frequencies given (Hz,
    /// uneven abscissa), in double precision.
    pub fn shock_spectrum(
        name: &str,
        ordinate_axis: Axis,
        frequency_hz: &[f64],
        values: Vec<f64>,
    ) -> Function {
        Function {
            function_type: FUNCTION_SHOCK_SPECTRUM,
            abscissa: Abscissa::Uneven(frequency_hz.to_vec()),
            abscissa_axis: Axis::new(DATA_FREQUENCY, "frequency", "Hz"),
            ..Function::real(name, ordinate_axis, values)
        }
    }

    /// The same function at response `node` and `direction`.
    pub fn at(mut self, node: i64, direction: i32) -> Function {
        self.response.node = node;
        self.response.direction = direction;
        self
    }

    /// The same function with ID line 4, the load case name (`beco`: the flight or test).
    pub fn with_load_case_name(mut self, name: &str) -> Function {
        self.id_lines[3] = name.into();
        self
    }

    fn real(name: &str, ordinate_axis: Axis, values: Vec<f64>) -> Function {
        Function {
            id_lines: [
                name.into(),
                format!("beco {}", env!("CARGO_PKG_VERSION")),
                "NONE".into(),
                "NONE".into(),
                "NONE".into(),
            ],
            function_type: FUNCTION_GENERAL,
            function_id: 0,
            version: 0,
            load_case: 0,
            response: Dof::default(),
            reference: Dof::default(),
            precision: Precision::Double,
            abscissa: Abscissa::Even {
                min: 0.0,
                increment: 1.0,
            },
            ordinate: Ordinate::Real(values),
            z_value: 0.0,
            abscissa_axis: Axis::unused(),
            ordinate_axis,
            denominator_axis: Axis::unused(),
            z_axis: Axis::unused(),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.ordinate.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ordinate.is_empty()
    }

    /// The abscissa of point `i`.
    pub fn abscissa_at(&self, i: usize) -> f64 {
        match &self.abscissa {
            Abscissa::Even { min, increment } => min + i as f64 * increment,
            Abscissa::Uneven(x) => x[i],
        }
    }

    /// ID line 1, unless it is `NONE` or blank.
    pub fn description(&self) -> Option<&str> {
        meaningful(&self.id_lines[0])
    }

    /// `NODE:DIR` of the response DOF.
    pub fn dof_label(&self) -> String {
        format!("{}:{}", self.response.node, self.response.direction)
    }

    /// The name `beco` gives the function: its ID line 1, or its DOF label.
    pub fn name(&self) -> String {
        self.description()
            .map_or_else(|| self.dof_label(), str::to_string)
    }

    fn is_time_history(&self) -> bool {
        self.function_type == FUNCTION_TIME_RESPONSE || self.abscissa_axis.data_type == DATA_TIME
    }

    fn is_shock_spectrum(&self) -> bool {
        self.function_type == FUNCTION_SHOCK_SPECTRUM
            || (self.function_type == FUNCTION_GENERAL
                && self.abscissa_axis.data_type == DATA_FREQUENCY)
    }
}

fn meaningful(text: &str) -> Option<&str> {
    let t = text.trim();
    (!t.is_empty() && !t.eq_ignore_ascii_case("NONE")).then_some(t)
}

/// What a file holds: its dataset 58 functions (with the encoding each had) and the
/// other datasets, skipped, as (dataset number, line).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UffFile {
    pub functions: Vec<(Function, Encoding)>,
    pub skipped: Vec<(i64, usize)>,
}

/// Reads a universal file.
pub fn read_uff(path: &Path) -> Result<UffFile, FlightError> {
    let file = std::fs::File::open(path).map_err(|e| FlightError::io(path, e))?;
    let size = file.metadata().map_err(|e| FlightError::io(path, e))?.len();
    parse_uff(std::io::BufReader::new(file), path, size)
}

/// Parses a universal file from `reader`, which holds `size` bytes; `origin` names it
/// in errors.
pub fn parse_uff(reader: impl BufRead, origin: &Path, size: u64) -> Result<UffFile, FlightError> {
    let mut input = Input {
        reader,
        origin,
        line: 0,
        consumed: 0,
        size,
    };
    let mut file = UffFile::default();
    while let Some(line) = input.next_line()? {
        if is_blank(&line) {
            continue;
        }
        if !is_delimiter(&line) {
            return Err(input.error(format!(
                "`{}`: expected `    -1`, the start of a dataset",
                shown(&line)
            )));
        }
        let start = input.line;
        let header = input
            .next_line()?
            .ok_or_else(|| input.error("the file ends after `    -1`".into()))?;
        let number = parse_int(column(&header, 0, 6))
            .ok_or_else(|| input.error(format!("`{}`: not a dataset number", shown(&header))))?;
        let binary = header.get(6).is_some_and(|b| b.eq_ignore_ascii_case(&b'b'));
        if number == 58 {
            let encoding = if binary {
                Encoding::Binary
            } else {
                Encoding::Ascii
            };
            let function = read_function(&mut input, &header, encoding, start)?;
            file.functions.push((function, encoding));
        } else if binary {
            return Err(input.error(format!(
                "binary dataset {number}b: only 58b is read, and another binary dataset cannot be skipped"
            )));
        } else {
            skip_dataset(&mut input, number)?;
            file.skipped.push((number, start));
        }
    }
    Ok(file)
}

struct Input<'a, R> {
    reader: R,
    origin: &'a Path,
    /// Number of the last line read (1-based).
    line: usize,
    consumed: u64,
    size: u64,
}

impl<R: BufRead> Input<'_, R> {
    /// The next line without its line end, or `None` at the end of the file.
    fn next_line(&mut self) -> Result<Option<Vec<u8>>, FlightError> {
        let mut buf = Vec::new();
        let read = (&mut self.reader)
            .take(MAX_LINE + 1)
            .read_until(b'\n', &mut buf)
            .map_err(|e| FlightError::io(self.origin, e))?;
        if read == 0 {
            return Ok(None);
        }
        self.line += 1;
        self.consumed += read as u64;
        if buf.last() == Some(&b'\n') {
            buf.pop();
        } else if read as u64 > MAX_LINE {
            return Err(self.error(format!("a line longer than {MAX_LINE} bytes")));
        }
        if buf.last() == Some(&b'\r') {
            buf.pop();
        }
        Ok(Some(buf))
    }

    fn read_bytes(&mut self, count: u64) -> Result<Vec<u8>, FlightError> {
        if count > self.size.saturating_sub(self.consumed) {
            return Err(self.error(format!(
                "the header claims {count} data bytes; the file has {} left",
                self.size.saturating_sub(self.consumed)
            )));
        }
        let mut bytes = vec![0u8; count as usize];
        self.reader
            .read_exact(&mut bytes)
            .map_err(|e| FlightError::io(self.origin, e))?;
        self.consumed += count;
        Ok(bytes)
    }

    fn error(&self, problem: String) -> FlightError {
        FlightError::malformed(self.origin, format!("line {}", self.line), problem)
    }
}

fn is_delimiter(line: &[u8]) -> bool {
    String::from_utf8_lossy(line).trim() == "-1"
}

fn is_blank(line: &[u8]) -> bool {
    line.iter().all(u8::is_ascii_whitespace)
}

/// A line as text for a message, cut to 80 characters.
fn shown(line: &[u8]) -> String {
    String::from_utf8_lossy(&line[..line.len().min(80)]).into_owned()
}

/// Columns `start..start + width` of a line (blank where the line is shorter).
fn column(line: &[u8], start: usize, width: usize) -> &str {
    let end = (start + width).min(line.len());
    let bytes = line.get(start.min(line.len())..end).unwrap_or(&[]);
    std::str::from_utf8(bytes).unwrap_or("\u{fffd}")
}

/// A Fortran integer field: blank is 0.
fn parse_int(field: &str) -> Option<i64> {
    let t = field.trim();
    if t.is_empty() {
        Some(0)
    } else {
        t.parse().ok()
    }
}

/// A Fortran real field: `E` or `D` exponent, blank is 0.
fn parse_real(field: &str) -> Option<f64> {
    let t = field.trim();
    if t.is_empty() {
        return Some(0.0);
    }
    t.replace(['D', 'd'], "E").parse().ok()
}

fn skip_dataset<R: BufRead>(input: &mut Input<R>, number: i64) -> Result<(), FlightError> {
    loop {
        match input.next_line()? {
            Some(line) if is_delimiter(&line) => return Ok(()),
            Some(_) => {}
            None => {
                return Err(input.error(format!(
                    "dataset {number} has no closing `    -1`: the file is truncated"
                )))
            }
        }
    }
}

/// Parses fixed-width fields: `widths` with `kinds` `i` (integer), `r` (real), `s`
/// (string) or `_` (skipped).
fn fields<'l>(line: &'l [u8], layout: &[(usize, char)]) -> Vec<(&'l str, char)> {
    let mut at = 0;
    layout
        .iter()
        .map(|&(width, kind)| {
            let f = column(line, at, width);
            at += width;
            (f, kind)
        })
        .filter(|(_, kind)| *kind != '_')
        .collect()
}

struct Record6 {
    function_type: i32,
    function_id: i64,
    version: i64,
    load_case: i64,
    response: Dof,
    reference: Dof,
}

fn read_function<R: BufRead>(
    input: &mut Input<R>,
    header: &[u8],
    encoding: Encoding,
    start: usize,
) -> Result<Function, FlightError> {
    let binary = match encoding {
        Encoding::Binary => Some(binary_header(input, header)?),
        Encoding::Ascii => None,
    };
    let mut lines = Vec::with_capacity(11);
    for record in 1..=11 {
        let line = input.next_line()?.ok_or_else(|| {
            input.error(format!(
                "dataset 58 opened at line {start} ends in its header, before record {record}"
            ))
        })?;
        if is_delimiter(&line) {
            return Err(input.error(format!(
                "dataset 58 opened at line {start} closes before its header record {record}"
            )));
        }
        lines.push(line);
    }
    let id_lines: [String; 5] =
        std::array::from_fn(|i| String::from_utf8_lossy(&lines[i]).trim_end().to_string());
    let first_header_line = input.line - 10;
    let record6 = record_6(&lines[5]).ok_or_else(|| {
        header_error(
            input,
            first_header_line + 5,
            6,
            "2(I5,I10),2(1X,10A1,I10,I4)",
        )
    })?;
    let form = record_7(&lines[6])
        .ok_or_else(|| header_error(input, first_header_line + 6, 7, "3I10,3E13.5"))?;
    let mut axes = Vec::with_capacity(4);
    for (k, line) in lines[7..11].iter().enumerate() {
        axes.push(axis_record(line).ok_or_else(|| {
            header_error(
                input,
                first_header_line + 7 + k,
                8 + k,
                "I10,3I5,2(1X,20A1)",
            )
        })?);
    }
    let data = match binary {
        Some(binary) => read_binary_data(input, &form, binary)?,
        None => read_ascii_data(input, &form)?,
    };
    let [abscissa_axis, ordinate_axis, denominator_axis, z_axis]: [Axis; 4] =
        axes.try_into().expect("four axis records");
    let (abscissa, ordinate) = split_data(&form, data);
    Ok(Function {
        id_lines,
        function_type: record6.function_type,
        function_id: record6.function_id,
        version: record6.version,
        load_case: record6.load_case,
        response: record6.response,
        reference: record6.reference,
        precision: form.precision,
        abscissa,
        ordinate,
        z_value: form.z_value,
        abscissa_axis,
        ordinate_axis,
        denominator_axis,
        z_axis,
    })
}

fn header_error<R>(input: &Input<R>, line: usize, record: usize, format: &str) -> FlightError {
    FlightError::malformed(
        input.origin,
        format!("line {line}"),
        format!("dataset 58 record {record} does not read as Format({format})"),
    )
}

fn record_6(line: &[u8]) -> Option<Record6> {
    let f = fields(
        line,
        &[
            (5, 'i'),
            (10, 'i'),
            (5, 'i'),
            (10, 'i'),
            (1, '_'),
            (10, 's'),
            (10, 'i'),
            (4, 'i'),
            (1, '_'),
            (10, 's'),
            (10, 'i'),
            (4, 'i'),
        ],
    );
    let int = |i: usize| parse_int(f[i].0);
    let text = |i: usize| f[i].0.trim().to_string();
    Some(Record6 {
        function_type: int(0)?.try_into().ok()?,
        function_id: int(1)?,
        version: int(2)?,
        load_case: int(3)?,
        response: Dof {
            entity: text(4),
            node: int(5)?,
            direction: int(6)?.try_into().ok()?,
        },
        reference: Dof {
            entity: text(7),
            node: int(8)?,
            direction: int(9)?.try_into().ok()?,
        },
    })
}

/// Record 7: the data form.
struct Form {
    complex: bool,
    precision: Precision,
    points: u64,
    even: bool,
    min: f64,
    increment: f64,
    z_value: f64,
}

impl Form {
    /// Values per point in record 12.
    fn per_point(&self) -> u64 {
        (if self.complex { 2 } else { 1 }) + u64::from(!self.even)
    }

    fn values(&self) -> u64 {
        self.points * self.per_point()
    }

    fn value_bytes(&self) -> u64 {
        match self.precision {
            Precision::Single => 4,
            Precision::Double => 8,
        }
    }
}

fn record_7(line: &[u8]) -> Option<Form> {
    let f = fields(
        line,
        &[
            (10, 'i'),
            (10, 'i'),
            (10, 'i'),
            (13, 'r'),
            (13, 'r'),
            (13, 'r'),
        ],
    );
    let fixed = || -> Option<(i64, i64, i64, f64, f64, f64)> {
        Some((
            parse_int(f[0].0)?,
            parse_int(f[1].0)?,
            parse_int(f[2].0)?,
            parse_real(f[3].0)?,
            parse_real(f[4].0)?,
            parse_real(f[5].0)?,
        ))
    };
    let loose = || -> Option<(i64, i64, i64, f64, f64, f64)> {
        let t: Vec<&str> = std::str::from_utf8(line).ok()?.split_whitespace().collect();
        if t.len() != 6 {
            return None;
        }
        Some((
            t[0].parse().ok()?,
            t[1].parse().ok()?,
            t[2].parse().ok()?,
            parse_real(t[3])?,
            parse_real(t[4])?,
            parse_real(t[5])?,
        ))
    };
    let (data_type, points, spacing, min, increment, z_value) = fixed().or_else(loose)?;
    let (complex, precision) = match data_type {
        2 => (false, Precision::Single),
        4 => (false, Precision::Double),
        5 => (true, Precision::Single),
        6 => (true, Precision::Double),
        _ => return None,
    };
    let even = match spacing {
        0 => false,
        1 => true,
        _ => return None,
    };
    Some(Form {
        complex,
        precision,
        points: points.try_into().ok()?,
        even,
        min,
        increment,
        z_value,
    })
}

fn axis_record(line: &[u8]) -> Option<Axis> {
    let f = fields(
        line,
        &[
            (10, 'i'),
            (5, 'i'),
            (5, 'i'),
            (5, 'i'),
            (1, '_'),
            (20, 's'),
            (1, '_'),
            (20, 's'),
        ],
    );
    let int = |i: usize| -> Option<i32> { parse_int(f[i].0)?.try_into().ok() };
    Some(Axis {
        data_type: int(0)?,
        length_exponent: int(1)?,
        force_exponent: int(2)?,
        temperature_exponent: int(3)?,
        label: f[4].0.trim().to_string(),
        units: f[5].0.trim().to_string(),
    })
}

/// The binary description of a 58b header line.
#[derive(Debug, Clone, Copy)]
struct BinaryHeader {
    little_endian: bool,
    ascii_lines: i64,
    bytes: i64,
}

fn binary_header<R: BufRead>(input: &Input<R>, header: &[u8]) -> Result<BinaryHeader, FlightError> {
    let f = fields(
        header,
        &[(7, '_'), (6, 'i'), (6, 'i'), (12, 'i'), (12, 'i')],
    );
    let values: Option<Vec<i64>> = f.iter().map(|(t, _)| parse_int(t)).collect();
    let Some([order, format, ascii_lines, bytes]) =
        values.and_then(|v| <[i64; 4]>::try_from(v).ok())
    else {
        return Err(input.error(format!(
            "`{}`: not a 58b header, Format(I6,1A1,I6,I6,I12,I12,I6,I6,I12,I12)",
            shown(header)
        )));
    };
    let little_endian = match order {
        1 => true,
        2 => false,
        other => {
            return Err(input.error(format!(
                "58b byte ordering {other}: 1 (little endian) or 2 (big endian)"
            )))
        }
    };
    if format != 2 {
        return Err(input.error(format!(
            "58b floating-point format {format}: only 2 (IEEE 754) is read (1 is DEC VMS, 3 IBM 370)"
        )));
    }
    if ascii_lines != 11 {
        return Err(input.error(format!(
            "58b header says {ascii_lines} ASCII lines follow; dataset 58 has 11"
        )));
    }
    Ok(BinaryHeader {
        little_endian,
        ascii_lines,
        bytes,
    })
}

/// Record 12 as read: the values in file order.
struct Data {
    values: Vec<f64>,
}

fn read_binary_data<R: BufRead>(
    input: &mut Input<R>,
    form: &Form,
    header: BinaryHeader,
) -> Result<Data, FlightError> {
    debug_assert_eq!(header.ascii_lines, 11);
    let width = form.value_bytes();
    let implied = form
        .values()
        .checked_mul(width)
        .ok_or_else(|| input.error(format!("{} points: too many for the file", form.points)))?;
    // X single, then Y double (12 bytes per real point), when the header says so.
    let single_abscissa = !form.even
        && form.precision == Precision::Double
        && header.bytes as u64 == form.points * (4 + 8 * (form.per_point() - 1));
    let total = if single_abscissa {
        header.bytes as u64
    } else {
        implied
    };
    let bytes = input.read_bytes(total)?;
    let mut values = Vec::with_capacity(form.values() as usize);
    let mut at = 0usize;
    let per_point = form.per_point() as usize;
    for k in 0..form.values() as usize {
        let width = if single_abscissa && k % per_point == 0 {
            4
        } else {
            width as usize
        };
        let chunk = &bytes[at..at + width];
        at += width;
        values.push(decode(chunk, header.little_endian));
    }
    // The closing `    -1` follows the data, perhaps after a line end.
    let mut closing = input.next_line()?;
    if closing.as_deref().is_some_and(is_blank) {
        closing = input.next_line()?;
    }
    match closing {
        Some(line) if is_delimiter(&line) => Ok(Data { values }),
        _ => Err(input.error(format!(
            "58b data of {total} bytes ({} points) is not followed by `    -1`: the header's \
             counts do not match the data (header byte count {})",
            form.points, header.bytes
        ))),
    }
}

fn decode(chunk: &[u8], little_endian: bool) -> f64 {
    match (chunk.len(), little_endian) {
        (4, true) => f64::from(f32::from_le_bytes(chunk.try_into().expect("4 bytes"))),
        (4, false) => f64::from(f32::from_be_bytes(chunk.try_into().expect("4 bytes"))),
        (_, true) => f64::from_le_bytes(chunk.try_into().expect("8 bytes")),
        (_, false) => f64::from_be_bytes(chunk.try_into().expect("8 bytes")),
    }
}

/// Field widths of record 12 in ASCII, cycling over the values.
fn ascii_widths(form: &Form) -> &'static [usize] {
    match (form.precision, form.even, form.complex) {
        (Precision::Single, _, _) => &[13],
        (Precision::Double, true, _) => &[20],
        (Precision::Double, false, false) => &[13, 20],
        (Precision::Double, false, true) => &[13, 20, 20],
    }
}

fn read_ascii_data<R: BufRead>(input: &mut Input<R>, form: &Form) -> Result<Data, FlightError> {
    let expected = form.values();
    let most = expected.min(input.size / 2) as usize;
    let mut values = Vec::with_capacity(most);
    let widths = ascii_widths(form);
    loop {
        let line = input.next_line()?.ok_or_else(|| {
            input.error(format!(
                "dataset 58 ends without its closing `    -1` after {} of {expected} values: the file is truncated",
                values.len()
            ))
        })?;
        if is_delimiter(&line) {
            break;
        }
        let before = values.len();
        if !parse_fixed(&line, widths, &mut values) {
            values.truncate(before);
            let text = String::from_utf8_lossy(&line);
            for token in text.split_whitespace() {
                let value = parse_real(token).ok_or_else(|| {
                    input.error(format!("`{token}` is not a number (dataset 58 record 12)"))
                })?;
                values.push(value);
            }
        }
        if values.len() as u64 > expected {
            return Err(input.error(format!(
                "more than the {expected} values record 7 announces ({} points)",
                form.points
            )));
        }
    }
    if (values.len() as u64) < expected {
        return Err(input.error(format!(
            "{} values where record 7 announces {expected} ({} points)",
            values.len(),
            form.points
        )));
    }
    Ok(Data { values })
}

/// Reads a data line by its fixed fields, continuing the cycle of widths from the
/// values already read; false if a field does not parse or text is left over.
fn parse_fixed(line: &[u8], widths: &[usize], values: &mut Vec<f64>) -> bool {
    let mut at = 0;
    let end = line
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(0, |p| p + 1);
    while at < end {
        let width = widths[values.len() % widths.len()];
        let Some(value) = std::str::from_utf8(&line[at..(at + width).min(line.len())])
            .ok()
            .filter(|f| !f.trim().is_empty())
            .and_then(parse_real)
        else {
            return false;
        };
        values.push(value);
        at += width;
    }
    true
}

fn split_data(form: &Form, data: Data) -> (Abscissa, Ordinate) {
    let v = data.values;
    let abscissa = if form.even {
        Abscissa::Even {
            min: form.min,
            increment: form.increment,
        }
    } else {
        Abscissa::Uneven(
            v.iter()
                .step_by(form.per_point() as usize)
                .copied()
                .collect(),
        )
    };
    let skip = usize::from(!form.even);
    let per_point = form.per_point() as usize;
    let ordinate = if form.complex {
        Ordinate::Complex(
            v.chunks_exact(per_point)
                .map(|p| [p[skip], p[skip + 1]])
                .collect(),
        )
    } else {
        Ordinate::Real(v.chunks_exact(per_point).map(|p| p[skip]).collect())
    };
    (abscissa, ordinate)
}

// ---------------------------------------------------------------------------------------
// Writing

/// Writes `functions` to `path` (atomically) in one encoding.
pub fn write_uff(
    path: &Path,
    functions: &[Function],
    encoding: Encoding,
) -> Result<(), FlightError> {
    let bytes = to_bytes(functions, encoding).map_err(|problem| FlightError::Write {
        file: path.display().to_string(),
        problem,
    })?;
    Ok(crate::io::write_bytes(path, &bytes)?)
}

/// The bytes of a universal file holding `functions`.
pub fn to_bytes(functions: &[Function], encoding: Encoding) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    for (index, function) in functions.iter().enumerate() {
        write_function(&mut out, function, encoding).map_err(|problem| {
            format!("function {} ({}): {problem}", index + 1, function.name())
        })?;
    }
    Ok(out)
}

fn write_function(out: &mut Vec<u8>, f: &Function, encoding: Encoding) -> Result<(), String> {
    let Ordinate::Real(values) = &f.ordinate else {
        return Err("complex ordinates are not written".into());
    };
    if values.is_empty() {
        return Err("no values".into());
    }
    check_abscissa(&f.abscissa, values.len())?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(format!("value {} at point {i} is not finite", values[i]));
    }
    let even = matches!(f.abscissa, Abscissa::Even { .. });
    let data: Vec<f64> = match &f.abscissa {
        Abscissa::Even { .. } => values.clone(),
        Abscissa::Uneven(x) => x.iter().zip(values).flat_map(|(a, b)| [*a, *b]).collect(),
    };
    let (width, data_type) = match f.precision {
        Precision::Single => (4u64, 2),
        Precision::Double => (8u64, 4),
    };
    let mut text = format!("{DELIMITER}\n    58");
    if encoding == Encoding::Binary {
        let bytes = data.len() as u64 * width;
        text.push_str(&format!(
            "b{:>6}{:>6}{:>12}{:>12}{:>6}{:>6}{:>12}{:>12}",
            1, 2, 11, bytes, 0, 0, 0, 0
        ));
    }
    text.push('\n');
    for line in &f.id_lines {
        let line = ascii(line, 80);
        text.push_str(if line.trim().is_empty() {
            "NONE"
        } else {
            &line
        });
        text.push('\n');
    }
    text.push_str(&format!(
        "{:>5}{:>10}{:>5}{:>10} {:<10}{:>10}{:>4} {:<10}{:>10}{:>4}\n",
        f.function_type,
        f.function_id,
        f.version,
        f.load_case,
        entity(&f.response.entity),
        f.response.node,
        f.response.direction,
        entity(&f.reference.entity),
        f.reference.node,
        f.reference.direction,
    ));
    let (min, increment) = match f.abscissa {
        Abscissa::Even { min, increment } => (min, increment),
        Abscissa::Uneven(_) => (0.0, 0.0),
    };
    text.push_str(&format!(
        "{:>10}{:>10}{:>10}{}{}{}\n",
        data_type,
        values.len(),
        u8::from(even),
        fortran_e(min, 13),
        fortran_e(increment, 13),
        fortran_e(f.z_value, 13),
    ));
    for axis in [
        &f.abscissa_axis,
        &f.ordinate_axis,
        &f.denominator_axis,
        &f.z_axis,
    ] {
        text.push_str(&format!(
            "{:>10}{:>5}{:>5}{:>5} {:<20} {:<20}\n",
            axis.data_type,
            axis.length_exponent,
            axis.force_exponent,
            axis.temperature_exponent,
            label(&axis.label),
            label(&axis.units),
        ));
    }
    out.extend_from_slice(text.as_bytes());
    match encoding {
        Encoding::Binary => {
            for &v in &data {
                match f.precision {
                    Precision::Single => out.extend_from_slice(&(v as f32).to_le_bytes()),
                    Precision::Double => out.extend_from_slice(&v.to_le_bytes()),
                }
            }
        }
        Encoding::Ascii => write_ascii_values(out, &data, f.precision, even),
    }
    out.extend_from_slice(format!("{DELIMITER}\n").as_bytes());
    Ok(())
}

fn check_abscissa(abscissa: &Abscissa, points: usize) -> Result<(), String> {
    match abscissa {
        Abscissa::Even { min, increment } => {
            if !(min.is_finite() && increment.is_finite() && *increment > 0.0) {
                return Err(format!(
                    "even abscissa from {min} by {increment}: both finite, the increment positive"
                ));
            }
        }
        Abscissa::Uneven(x) => {
            if x.len() != points {
                return Err(format!("{} abscissa values for {points} points", x.len()));
            }
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(format!("abscissa {} at point {i} is not finite", x[i]));
            }
        }
    }
    Ok(())
}

fn write_ascii_values(out: &mut Vec<u8>, data: &[f64], precision: Precision, even: bool) {
    let (widths, per_line): (&[usize], usize) = match (precision, even) {
        (Precision::Single, _) => (&[13], 6),
        (Precision::Double, true) => (&[20], 4),
        (Precision::Double, false) => (&[13, 20], 4),
    };
    let mut line = String::with_capacity(81);
    for (k, &v) in data.iter().enumerate() {
        let v = match precision {
            Precision::Single => f64::from(v as f32),
            Precision::Double => v,
        };
        line.push_str(&fortran_e(v, widths[k % widths.len()]));
        if (k + 1) % per_line == 0 || k + 1 == data.len() {
            line.push('\n');
            out.extend_from_slice(line.as_bytes());
            line.clear();
        }
    }
}

/// `value` in E notation, right-aligned in `width` columns with at least one blank
/// before it, with as many digits as fit: `  1.2345678E+00`.
pub fn fortran_e(value: f64, width: usize) -> String {
    for digits in (0..width).rev() {
        let text = e_notation(value, digits);
        if text.len() < width {
            return format!("{text:>width$}");
        }
    }
    format!("{:>width$}", e_notation(value, 0))
}

fn e_notation(value: f64, digits: usize) -> String {
    let text = format!("{value:.digits$e}");
    let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let sign = if exponent < 0 { '-' } else { '+' };
    format!("{mantissa}E{sign}{:02}", exponent.abs())
}

/// Printable ASCII, cut to `width` characters.
fn ascii(text: &str, width: usize) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii() && !c.is_ascii_control() {
                c
            } else {
                '?'
            }
        })
        .take(width)
        .collect()
}

fn entity(text: &str) -> String {
    let t = ascii(text.trim(), 10);
    if t.is_empty() {
        "NONE".into()
    } else {
        t
    }
}

fn label(text: &str) -> String {
    let t = ascii(text.trim(), 20);
    if t.is_empty() {
        "NONE".into()
    } else {
        t
    }
}

// ---------------------------------------------------------------------------------------
// Records and spectra

/// Reads a universal file as a flight record: its time histories as channels (see the
/// module docs).
pub fn read_uff_record(path: &Path, options: &ReadOptions) -> Result<FlightRecord, FlightError> {
    let file = read_uff(path)?;
    let mut record = FlightRecord::new(path, RecordFormat::Uff);
    record.read_mode = "streamed";
    for (number, line) in &file.skipped {
        record.problems.push(note(
            None,
            format!("dataset {number} at line {line} is not a function (dataset 58)"),
        ));
    }
    let mut histories = Vec::new();
    for (index, (function, encoding)) in file.functions.iter().enumerate() {
        let why_not = if !function.is_time_history() {
            Some(format!(
                "function type {} with abscissa data type {}: not a time history",
                function.function_type, function.abscissa_axis.data_type
            ))
        } else if matches!(function.ordinate, Ordinate::Complex(_)) {
            Some("complex ordinate: not a time history".to_string())
        } else {
            None
        };
        match why_not {
            Some(why) => record.problems.push(note(
                Some(function.name()),
                format!("dataset 58 #{}: {why}", index + 1),
            )),
            None => histories.push((function, *encoding)),
        }
    }
    let names = channel_names(path, &histories, &options.dataset_names)?;
    for ((function, encoding), name) in histories.iter().zip(names) {
        record.channels.push(channel(function, *encoding, name));
    }
    let cases: Vec<Option<&str>> = histories
        .iter()
        .map(|(f, _)| meaningful(&f.id_lines[3]))
        .collect();
    if let Some(Some(case)) = cases.first() {
        if cases.iter().all(|c| c == &Some(*case)) {
            record.flight.flight = Some(case.to_string());
        }
    }
    Ok(record)
}

fn note(channel: Option<String>, message: String) -> Problem {
    Problem {
        kind: ProblemKind::Skipped,
        channel,
        time_ns: None,
        message,
    }
}

/// The channels' names: as given (one per time history, in file order), or each
/// function's name, made unique by its position where two are alike.
fn channel_names(
    path: &Path,
    histories: &[(&Function, Encoding)],
    given: &[String],
) -> Result<Vec<String>, FlightError> {
    if !given.is_empty() {
        if given.len() != histories.len() {
            let problem = format!(
                "{} time histories in the file, {} name(s) given ({}): give one name per time history, in file order",
                histories.len(),
                given.len(),
                given.join(",")
            );
            return Err(FlightError::malformed(path, "channels", problem));
        }
        return Ok(given.to_vec());
    }
    let names: Vec<String> = histories.iter().map(|(f, _)| f.name()).collect();
    Ok(names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            if names.iter().filter(|n| *n == name).count() > 1 {
                format!("{name} #{}", i + 1)
            } else {
                name.clone()
            }
        })
        .collect())
}

fn channel(function: &Function, encoding: Encoding, name: String) -> Channel {
    let schema = match (encoding, function.precision) {
        (Encoding::Ascii, _) => "uff58",
        (Encoding::Binary, Precision::Single) => "uff58b float32",
        (Encoding::Binary, Precision::Double) => "uff58b float64",
    };
    let mut c = Channel::new(name, schema);
    c.unit = function.ordinate_axis.units_label().map(|u| {
        if u.eq_ignore_ascii_case("g") {
            "g".to_string()
        } else {
            u.to_string()
        }
    });
    if let Abscissa::Even { increment, .. } = function.abscissa {
        c.declared_rate_hz = Some(1.0 / increment);
    }
    c.times_ns = (0..function.len())
        .map(|i| (function.abscissa_at(i) * 1e9).round() as i64)
        .collect();
    if let Ordinate::Real(values) = &function.ordinate {
        c.values = values.clone();
    }
    c
}

/// A spectrum read from a universal file.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    pub name: String,
    pub frequency_hz: Vec<f64>,
    pub values: Vec<f64>,
    /// The ordinate's units label, when the file gives one.
    pub unit: Option<String>,
}

/// The shock response spectra of a universal file (see the module docs).
pub fn read_spectra(path: &Path) -> Result<Vec<Spectrum>, FlightError> {
    let file = read_uff(path)?;
    let spectra: Vec<Spectrum> = file
        .functions
        .iter()
        .filter(|(f, _)| f.is_shock_spectrum())
        .filter_map(|(f, _)| match &f.ordinate {
            Ordinate::Real(values) => Some(Spectrum {
                name: f.name(),
                frequency_hz: (0..f.len()).map(|i| f.abscissa_at(i)).collect(),
                values: values.clone(),
                unit: f.ordinate_axis.units_label().map(str::to_string),
            }),
            Ordinate::Complex(_) => None,
        })
        .collect();
    if spectra.is_empty() {
        return Err(FlightError::malformed(
            path,
            "datasets",
            format!(
                "no shock response spectrum (dataset 58 of function type 24, or type 0 with a frequency abscissa) among its {} function(s)",
                file.functions.len()
            ),
        ));
    }
    Ok(spectra)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(bytes: &[u8]) -> Result<UffFile, FlightError> {
        parse_uff(bytes, Path::new("test.uff"), bytes.len() as u64)
    }

    fn sample_functions() -> Vec<Function> {
        let accel = Axis::new(DATA_ACCELERATION, "theta16_ddot", "rad/s^2");
        vec![
            Function::time_response(
                "accel_rad_s2",
                accel.clone(),
                -0.01,
                2.5e-4,
                vec![0.0, 1.5, -2.25e-7, 3.0e12, -4.0],
            )
            .at(16, DIRECTION_ROLL)
            .with_load_case_name("test"),
            Function::shock_spectrum(
                "srs_rad_s2",
                accel,
                &[5.0, 5.297315471796477, 200.0],
                vec![1.0, 2.0, 0.125],
            )
            .at(16, DIRECTION_ROLL),
        ]
    }

    #[test]
    fn fortran_fields_keep_a_blank_and_the_most_digits() {
        assert_eq!(fortran_e(1.0, 13), " 1.000000E+00");
        assert_eq!(fortran_e(-1.0, 13), " -1.00000E+00");
        assert_eq!(fortran_e(2.5e-4, 20), " 2.5000000000000E-04");
        assert_eq!(fortran_e(-1.5e-120, 20), " -1.50000000000E-120");
        assert_eq!(fortran_e(0.0, 13).len(), 13);
    }

    #[test]
    fn ascii_and_binary_round_trip() {
        let functions = sample_functions();
        for encoding in [Encoding::Ascii, Encoding::Binary] {
            let bytes = to_bytes(&functions, encoding).unwrap();
            let file = parse(&bytes).unwrap();
            assert_eq!(file.functions.len(), 2);
            for ((read, e), written) in file.functions.iter().zip(&functions) {
                assert_eq!(*e, encoding);
                assert_eq!(read.id_lines[0], written.id_lines[0]);
                assert_eq!(read.response, written.response);
                assert_eq!(read.function_type, written.function_type);
                assert_eq!(read.ordinate_axis, written.ordinate_axis);
                let (Ordinate::Real(a), Ordinate::Real(b)) = (&read.ordinate, &written.ordinate)
                else {
                    panic!("real ordinates");
                };
                for (x, y) in a.iter().zip(b) {
                    let tolerance = if encoding == Encoding::Binary {
                        0.0
                    } else {
                        1e-13
                    };
                    assert!((x - y).abs() <= tolerance * y.abs(), "{x} vs {y}");
                }
                for i in 0..read.len() {
                    let (x, y) = (read.abscissa_at(i), written.abscissa_at(i));
                    assert!((x - y).abs() <= 1e-6 * y.abs().max(1e-3), "{x} vs {y}");
                }
            }
        }
    }

    #[test]
    fn single_precision_and_big_endian_read() {
        let mut f = sample_functions().remove(0);
        f.precision = Precision::Single;
        let bytes = to_bytes(&[f.clone()], Encoding::Ascii).unwrap();
        let read = parse(&bytes).unwrap().functions.remove(0).0;
        assert_eq!(read.precision, Precision::Single);
        let Ordinate::Real(v) = read.ordinate else {
            panic!()
        };
        assert!((v[4] + 4.0).abs() < 1e-6 && (v[3] / 3.0e12 - 1.0).abs() < 1e-6);
        // Big-endian 58b, written by hand.
        let mut bytes = to_bytes(&[f], Encoding::Binary).unwrap();
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let header_end = text.find("     1     2").unwrap();
        bytes[header_end + 5] = b'2';
        let data_start = bytes.len() - 7 - 5 * 4;
        for k in 0..5 {
            bytes[data_start + 4 * k..data_start + 4 * k + 4].reverse();
        }
        let read = parse(&bytes).unwrap().functions.remove(0).0;
        let Ordinate::Real(v) = read.ordinate else {
            panic!()
        };
        assert_eq!(v[1], 1.5);
    }

    #[test]
    fn crlf_loose_fields_and_other_datasets() {
        let text = "    -1\r\n   151\r\nmodel\r\n    -1\r\n    -1\r\n    58\r\nch12\r\nNONE\r\nNONE\r\nRanger VI\r\nNONE\r\n    1         0    0         0 NONE              43   1 NONE               0   0\r\n         4         3         1  0.00000E+00  1.00000E-03  0.00000E+00\r\n        17    0    0    0 time                 s\r\n        12    0    0    0 accel                g\r\n         0    0    0    0 NONE                 NONE\r\n         0    0    0    0 NONE                 NONE\r\n 1.0D+00  2.0 3.0\r\n    -1\r\n";
        let file = parse(text.as_bytes()).unwrap();
        assert_eq!(file.skipped, vec![(151, 1)]);
        let f = &file.functions[0].0;
        assert_eq!(f.name(), "ch12");
        assert_eq!(f.ordinate, Ordinate::Real(vec![1.0, 2.0, 3.0]));
        assert_eq!(f.abscissa_at(2), 2e-3);
    }

    #[test]
    fn damaged_files_are_refused_with_the_line() {
        let bytes = to_bytes(&sample_functions()[..1], Encoding::Ascii).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        // Truncated in the data.
        let cut = &bytes[..bytes.len() - 30];
        let error = parse(cut).unwrap_err().to_string();
        assert!(error.contains("truncated"), "{error}");
        // A point count beyond the data.
        let bad = text.replacen(
            "         4         5         1",
            "         4         9         1",
            1,
        );
        let error = parse(bad.as_bytes()).unwrap_err().to_string();
        assert!(
            error.contains("5 values where record 7 announces 9"),
            "{error}"
        );
        // A binary count beyond the file, and a bad byte order.
        let mut binary = to_bytes(&sample_functions()[..1], Encoding::Binary).unwrap();
        let text = String::from_utf8_lossy(&binary).into_owned();
        let at = text.find("         4         5").unwrap();
        binary[at + 19] = b'9';
        let error = parse(&binary).unwrap_err().to_string();
        assert!(error.contains("the file has"), "{error}");
        let order = text.replacen("58b     1", "58b     7", 1);
        let error = parse(order.as_bytes()).unwrap_err().to_string();
        assert!(error.contains("byte ordering 7"), "{error}");
        assert!(parse(b"hello\n")
            .unwrap_err()
            .to_string()
            .contains("line 1"));
    }
}
