//! CSV records: a header line `time_s,NAME,...`, then one row per time. `time_s` is read
//! exactly to the nanosecond when written in plain decimal (it is what [`write_csv`]
//! writes), values as `f64` (`NaN`, `nan` or an empty cell are non-finite samples). Every
//! channel shares the `time_s` column. A column's unit is its name's suffix where that is
//! one beco writes (`_g`, `_rad_s2`, `_in_lb`, `_ft_lb`, `_n_m`: a truth torque is no
//! accelerometer, and is neither judged clipped nor written as g), else unknown (taken as
//! g by a conversion).

use super::{Channel, FlightError, FlightRecord, RecordFormat, Seconds, NS_PER_S};
use crate::io::csv::{Reader, Writer};
use std::path::Path;

/// Reads a CSV record, streaming it row by row through the one CSV
/// [`Reader`] (reused buffers, no allocation per row; values
/// parsed by `fast-float2`, correctly rounded like `str::parse`).
pub fn read_csv(path: &Path) -> Result<FlightRecord, FlightError> {
    let file = std::fs::File::open(path).map_err(|e| FlightError::io(path, e))?;
    let mut rows = Reader::new(std::io::BufReader::with_capacity(1 << 16, file));
    let header = rows.next_row().map_err(|e| FlightError::io(path, e))?;
    let header = header.ok_or_else(|| {
        FlightError::malformed(path, "line 1", "empty file: expected a header `time_s,...`")
    })?;
    let names: Vec<&str> = header.iter().collect();
    if names[0] != "time_s" || names.len() < 2 {
        let problem = format!(
            "header `{}`: expected `time_s` then one column per channel",
            names.join(",")
        );
        return Err(FlightError::malformed(
            path,
            format!("line {}", header.line),
            problem,
        ));
    }
    let mut record = FlightRecord::new(path, RecordFormat::Csv);
    record.read_mode = "streamed";
    record.channels = names[1..]
        .iter()
        .map(|name| {
            let mut channel = Channel::new(*name, "csv");
            channel.unit = unit_of_column(name).map(String::from);
            channel
        })
        .collect();
    let columns = names.len();
    while let Some(row) = rows.next_row().map_err(|e| FlightError::io(path, e))? {
        let place = || format!("line {}", row.line);
        if row.len() != columns {
            let problem = format!("{} cells, the header has {columns}", row.len());
            return Err(FlightError::malformed(path, place(), problem));
        }
        let time_cell = row.get(0).unwrap_or_default();
        let time_ns = parse_seconds_ns(time_cell).ok_or_else(|| {
            FlightError::malformed(path, place(), format!("time_s `{time_cell}` is not a time"))
        })?;
        for (channel, cell) in record.channels.iter_mut().zip(row.iter().skip(1)) {
            let value = parse_value(cell).ok_or_else(|| FlightError::Channel {
                file: path.display().to_string(),
                channel: channel.name.clone(),
                time_ns: Some(time_ns),
                problem: format!("{}: `{cell}` is not a number", place()),
            })?;
            channel.times_ns.push(time_ns);
            channel.values.push(value);
        }
    }
    Ok(record)
}

/// The unit a column's name states by the suffix beco gives it, if any.
fn unit_of_column(name: &str) -> Option<&'static str> {
    const SUFFIXES: [(&str, &str); 5] = [
        ("_rad_s2", "rad/s^2"),
        ("_in_lb", "in*lb"),
        ("_ft_lb", "ft*lb"),
        ("_n_m", "N*m"),
        ("_g", "g"),
    ];
    let lower = name.to_ascii_lowercase();
    SUFFIXES
        .iter()
        .find(|(suffix, _)| lower.ends_with(suffix) && lower.len() > suffix.len())
        .map(|&(_, unit)| unit)
}

/// A cell's value: a number as `str::parse` reads it (`NaN`, `inf` included), NaN for
/// an empty cell.
fn parse_value(cell: &str) -> Option<f64> {
    if cell.is_empty() {
        return Some(f64::NAN);
    }
    fast_float2::parse(cell).ok()
}

/// Seconds to integer ns: exact for plain decimals (up to 9 fraction digits, more are
/// rounded), through `f64` for exponent notation.
pub fn parse_seconds_ns(text: &str) -> Option<i64> {
    let (negative, digits) = match text.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, text.strip_prefix('+').unwrap_or(text)),
    };
    let plain = !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit() || b == b'.');
    if !plain || digits.matches('.').count() > 1 {
        let seconds: f64 = text.parse().ok()?;
        let ns = (seconds * 1e9).round();
        return (ns.is_finite() && ns.abs() < 9.2e18).then_some(ns as i64);
    }
    let (whole, fraction) = digits.split_once('.').unwrap_or((digits, ""));
    let whole: i64 = if whole.is_empty() {
        0
    } else {
        whole.parse().ok()?
    };
    let mut fraction_ns: i64 = 0;
    for (i, b) in fraction.bytes().take(9).enumerate() {
        fraction_ns += i64::from(b - b'0') * 10_i64.pow(8 - i as u32);
    }
    if fraction.as_bytes().get(9).is_some_and(|&b| b >= b'5') {
        fraction_ns += 1;
    }
    let ns = whole.checked_mul(NS_PER_S)?.checked_add(fraction_ns)?;
    Some(if negative { -ns } else { ns })
}

/// A CSV table: `time_s` (seconds from `origin_ns`, exact to the ns) then one column per
/// channel; every column must have one value per time.
pub struct Table<'a> {
    pub times_ns: &'a [i64],
    pub origin_ns: i64,
    pub columns: Vec<(String, &'a [f64])>,
}

impl Table<'_> {
    /// The CSV text. Values are written with the shortest representation that reads back
    /// to the same `f64`.
    pub fn to_csv(&self) -> String {
        let names = std::iter::once("time_s").chain(self.columns.iter().map(|(n, _)| n.as_str()));
        let mut writer = Writer::new(names);
        // About 20 bytes a cell: one allocation instead of a doubling series.
        writer.reserve(20 * self.times_ns.len() * (self.columns.len() + 1));
        for (i, &t) in self.times_ns.iter().enumerate() {
            writer.value(Seconds(t - self.origin_ns));
            for (_, values) in &self.columns {
                writer.number(values[i]);
            }
            writer.end_row();
        }
        writer.finish()
    }
}

/// Writes a table atomically.
pub fn write_csv(path: &Path, table: &Table<'_>) -> Result<(), FlightError> {
    if let Some((name, values)) = table
        .columns
        .iter()
        .find(|(_, v)| v.len() != table.times_ns.len())
    {
        return Err(FlightError::Write {
            file: path.display().to_string(),
            problem: format!(
                "column {name} has {} values for {} times",
                values.len(),
                table.times_ns.len()
            ),
        });
    }
    Ok(crate::io::write_bytes(path, table.to_csv().as_bytes())?)
}

/// The record's channels as a table, when they share their time stamps.
pub fn record_table(record: &FlightRecord) -> Result<Table<'_>, FlightError> {
    let first = record.channels.first().ok_or_else(|| FlightError::Write {
        file: record.source.clone(),
        problem: "the record has no sample channel to write".into(),
    })?;
    if let Some(other) = record
        .channels
        .iter()
        .find(|c| c.times_ns != first.times_ns)
    {
        return Err(FlightError::Channel {
            file: record.source.clone(),
            channel: other.name.clone(),
            time_ns: other.start_ns(),
            problem: format!(
                "its time stamps differ from {}'s: a CSV table needs one time base (convert with a spec, or write MCAP)",
                first.name
            ),
        });
    }
    Ok(Table {
        times_ns: &first.times_ns,
        origin_ns: record.start_ns().unwrap_or(0),
        columns: record
            .channels
            .iter()
            .map(|c| (c.name.clone(), c.values.as_slice()))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::format_seconds;

    proptest::proptest! {
        /// Oracle: integer arithmetic. Writing then reading `time_s` gives back the ns.
        #[test]
        fn seconds_round_trip(ns in -4_000_000_000_000_000_000_i64..4_000_000_000_000_000_000) {
            proptest::prop_assert_eq!(parse_seconds_ns(&format_seconds(ns)), Some(ns));
        }
    }

    #[test]
    fn seconds_parse_exactly() {
        assert_eq!(parse_seconds_ns("1.000000001"), Some(1_000_000_001));
        assert_eq!(parse_seconds_ns("-0.5"), Some(-500_000_000));
        assert_eq!(parse_seconds_ns("12"), Some(12 * NS_PER_S));
        assert_eq!(parse_seconds_ns("1e-3"), Some(1_000_000));
        assert_eq!(parse_seconds_ns("0.0000000005"), Some(1));
        assert_eq!(parse_seconds_ns("x"), None);
        assert_eq!(parse_seconds_ns("1.2.3"), None);
    }
}
