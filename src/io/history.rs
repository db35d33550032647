//! Torque histories from CSV files ([`TimeHistory::load`]): `time_s`, then one column
//! per input, read with the one CSV [`Reader`].

use super::csv::Reader;
use crate::response::{ResponseError, TimeHistory};
use std::io::BufRead;
use std::path::Path;

/// Relative deviation of a time step from the first step beyond which the time is not
/// uniform: loose enough for times printed with few digits (1/3000 s to 6 decimals is off
/// by 0.3 %), tight enough to catch a missing or doubled sample.
const UNIFORM_TOLERANCE: f64 = 0.01;

impl TimeHistory {
    /// Reads a CSV file.
    pub fn load(path: &Path) -> Result<TimeHistory, ResponseError> {
        let shown = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|source| ResponseError::Read {
            path: shown.clone(),
            source,
        })?;
        TimeHistory::from_csv(std::io::BufReader::with_capacity(1 << 16, file), &shown)
    }

    /// Parses CSV text; `origin` names it in errors.
    pub fn from_csv_str(text: &str, origin: &str) -> Result<TimeHistory, ResponseError> {
        TimeHistory::from_csv(text.as_bytes(), origin)
    }

    /// Parses CSV; `origin` names it in errors. A byte-order mark, blank lines and lines
    /// starting with `#` are skipped. Time must be finite, increasing and uniform; values
    /// finite.
    pub fn from_csv(input: impl BufRead, origin: &str) -> Result<TimeHistory, ResponseError> {
        let error = |line: usize, problem: String| ResponseError::Csv {
            path: origin.to_string(),
            line,
            problem,
        };
        let read = |source| ResponseError::Read {
            path: origin.to_string(),
            source,
        };
        let mut rows = Reader::new(input).skip_comments();
        let header = rows.next_row().map_err(read)?.ok_or_else(|| {
            error(
                1,
                "the file is empty; expected a header `time_s,...`".into(),
            )
        })?;
        let header_line = header.line;
        let names: Vec<String> = header.iter().map(String::from).collect();
        if names[0] != "time_s" {
            return Err(error(
                header_line,
                format!("the first column is `{}`; it must be `time_s`", names[0]),
            ));
        }
        if names.len() < 2 {
            return Err(error(header_line, "no torque column after `time_s`".into()));
        }
        let mut clock = Clock::default();
        let mut columns = vec![Vec::new(); names.len() - 1];
        let mut accept = |line: usize, c: usize, value: f64| {
            if !value.is_finite() {
                return Err(error(
                    line,
                    format!(
                        "column `{}`: the value is {value}; values must be finite",
                        names[c]
                    ),
                ));
            }
            if c == 0 {
                clock.tick(value).map_err(|p| error(line, p))?;
            } else {
                columns[c - 1].push(value);
            }
            Ok(())
        };
        let count = |line: usize, cells: usize| {
            if cells == names.len() {
                return Ok(());
            }
            let problem = format!(
                "{cells} field(s), but the header has {} columns",
                names.len()
            );
            Err(error(line, problem))
        };
        let mut last_line = header_line;
        let mut values = Vec::with_capacity(names.len());
        loop {
            // Rows of plain numbers straight from the buffer; anything else as a row.
            if let Some(line) = rows.next_numbers(&mut values).map_err(read)? {
                last_line = line;
                count(line, values.len())?;
                for (c, &value) in values.iter().enumerate() {
                    accept(line, c, value)?;
                }
                continue;
            }
            let Some(row) = rows.next_row().map_err(read)? else {
                break;
            };
            let line = row.line;
            last_line = line;
            count(line, row.len())?;
            for (c, field) in row.iter().enumerate() {
                let value: f64 = field.parse().map_err(|_| {
                    error(
                        line,
                        format!("column `{}`: `{field}` is not a number", names[c]),
                    )
                })?;
                accept(line, c, value)?;
            }
        }
        let Some((start_s, dt_s)) = clock.uniform() else {
            return Err(error(
                last_line,
                format!("{} sample(s); a time history needs at least 2", clock.count),
            ));
        };
        Ok(TimeHistory {
            start_s,
            dt_s,
            names: names[1..].to_vec(),
            columns,
        })
    }
}

/// The time column as read so far: what its checks need, not every time.
#[derive(Debug, Default)]
struct Clock {
    count: usize,
    first: f64,
    first_step: f64,
    last: f64,
}

impl Clock {
    /// Takes the next time `t` when it continues the increasing, uniform time so far.
    fn tick(&mut self, t: f64) -> Result<(), String> {
        let last = self.last;
        if self.count > 0 && t <= last {
            return Err(format!(
                "time {t} s does not follow {last} s; time must increase"
            ));
        }
        match self.count {
            0 => self.first = t,
            1 => self.first_step = t - last,
            _ => {
                let (step, first_step) = (t - last, self.first_step);
                if (step - first_step).abs() > UNIFORM_TOLERANCE * first_step {
                    return Err(format!(
                        "time step {step} s (from {last} s to {t} s) differs from the first step \
                         {first_step} s; the time must be uniformly sampled"
                    ));
                }
            }
        }
        self.last = t;
        self.count += 1;
        Ok(())
    }

    /// The start and the mean step, once there are two times.
    fn uniform(&self) -> Option<(f64, f64)> {
        (self.count >= 2).then(|| {
            (
                self.first,
                (self.last - self.first) / (self.count - 1) as f64,
            )
        })
    }
}
