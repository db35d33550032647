//! Measured modes given as a table (a modal survey, a test report, another tool's
//! identification), read with the one CSV [`Reader`]: a header naming the columns
//!
//! ```text
//! source,mode,frequency_hz,frequency_std_hz,damping_ratio,damping_std
//! Ranger VI,1,11.91,0.02,0.0201,0.002
//! Ranger VI,,34.51,0.05,,
//! ```
//!
//! `frequency_hz` is required; `source` (default `table`), `mode` (the 1-based
//! elastic mode of the model it is, or empty to pair it by frequency),
//! `frequency_std_hz` (default 0: only the update's floor), `damping_ratio` and
//! `damping_std` may be absent or empty. Lines starting with `#` are comments. The modes
//! read are the core's [`MeasuredMode`]s, paired with a model's by
//! [`crate::update::measured::pair`].

use super::csv::{Reader, Row};
use crate::update::measured::MeasuredMode;

/// A measured-mode table that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{origin}:{line}: {problem}")]
pub struct MeasuredError {
    pub origin: String,
    pub line: usize,
    pub problem: String,
}

const COLUMNS: [&str; 6] = [
    "source",
    "mode",
    "frequency_hz",
    "frequency_std_hz",
    "damping_ratio",
    "damping_std",
];

/// Parses a measured-mode table (see the module docs); `origin` names it in errors.
pub fn from_csv_str(text: &str, origin: &str) -> Result<Vec<MeasuredMode>, MeasuredError> {
    let bad = |line: usize, problem: String| MeasuredError {
        origin: origin.to_string(),
        line,
        problem,
    };
    let mut rows = Reader::new(text.as_bytes()).skip_comments();
    let next = |rows: &mut Reader<&[u8]>| -> Result<Option<(usize, Vec<String>)>, MeasuredError> {
        let at = rows.line_number() + 1;
        let row = rows.next_row().map_err(|e| bad(at, e.to_string()))?;
        Ok(row.map(|r: Row<'_>| (r.line, r.iter().map(String::from).collect())))
    };
    let (header_line, names) =
        next(&mut rows)?.ok_or_else(|| bad(1, "no header line (frequency_hz, ...)".into()))?;
    if let Some(unknown) = names.iter().find(|n| !COLUMNS.contains(&n.as_str())) {
        let known = COLUMNS.join(", ");
        let problem = format!("unknown column `{unknown}`; the columns are {known}");
        return Err(bad(header_line, problem));
    }
    if !names.iter().any(|n| n == "frequency_hz") {
        return Err(bad(header_line, "no frequency_hz column".into()));
    }
    let mut modes = Vec::new();
    while let Some((line, fields)) = next(&mut rows)? {
        if fields.len() != names.len() {
            let problem = format!("{} fields for {} columns", fields.len(), names.len());
            return Err(bad(line, problem));
        }
        modes.push(mode(&names, &fields).map_err(|problem| bad(line, problem))?);
    }
    if modes.is_empty() {
        return Err(bad(
            header_line,
            "no measured modes below the header".into(),
        ));
    }
    Ok(modes)
}

/// One row of the table, named by the header `names`.
fn mode(names: &[String], fields: &[String]) -> Result<MeasuredMode, String> {
    let field = |name: &str| {
        let column = names.iter().position(|n| n == name)?;
        Some(fields[column].as_str()).filter(|f| !f.is_empty())
    };
    let number = |name: &str| -> Result<Option<f64>, String> {
        field(name)
            .map(|f| {
                f.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v >= 0.0)
                    .ok_or_else(|| format!("{name} `{f}` is not a finite non-negative number"))
            })
            .transpose()
    };
    let frequency_hz = number("frequency_hz")?
        .filter(|&f| f > 0.0)
        .ok_or_else(|| {
            let shown = field("frequency_hz").unwrap_or("");
            format!("frequency_hz `{shown}` must be positive")
        })?;
    let elastic_mode = field("mode")
        .map(|m| {
            m.parse::<usize>()
                .ok()
                .filter(|&m| m >= 1)
                .ok_or_else(|| format!("mode `{m}` is not a 1-based mode index"))
        })
        .transpose()?;
    Ok(MeasuredMode {
        source: field("source").unwrap_or("table").to_string(),
        elastic_mode,
        frequency_hz,
        frequency_std_hz: number("frequency_std_hz")?.unwrap_or(0.0),
        damping_ratio: number("damping_ratio")?,
        damping_std: number("damping_std")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_read_and_its_errors_have_a_line() {
        let text = "\u{feff}# survey\nsource,mode,frequency_hz,frequency_std_hz,damping_ratio,damping_std\n\
                    A,1,11.9,0.02,0.02,0.002\r\n\"B, second\",,34.5,,,\n";
        let modes = from_csv_str(text, "m.csv").unwrap();
        assert_eq!(modes.len(), 2);
        assert_eq!(modes[0].elastic_mode, Some(1));
        assert_eq!(modes[0].damping_std, Some(0.002));
        assert_eq!(modes[1].source, "B, second");
        assert_eq!(modes[1].elastic_mode, None);
        assert_eq!(modes[1].damping_ratio, None);
        assert_eq!(modes[1].frequency_std_hz, 0.0);
        let error = |t: &str| from_csv_str(t, "m.csv").unwrap_err().to_string();
        assert_eq!(
            error("frequency_hz\n-3\n"),
            "m.csv:2: frequency_hz `-3` is not a finite non-negative number"
        );
        assert_eq!(
            error("frequency_hz\n0\n"),
            "m.csv:2: frequency_hz `0` must be positive"
        );
        assert!(error("frequency_hz,zeta\n1,2\n").starts_with("m.csv:1: unknown column `zeta`"));
        assert!(error("mode\n1\n").starts_with("m.csv:1: no frequency_hz column"));
        assert!(error("frequency_hz,mode\n1\n").contains("1 fields for 2 columns"));
        assert!(error("frequency_hz,mode\n1,0\n").contains("not a 1-based mode index"));
        assert!(error("frequency_hz\n").contains("no measured modes"));
        assert!(error("").contains("no header"));
    }
}
