//! Measured modes given as a table (a modal survey, a test report, another tool's
//! identification): CSV with a header naming the columns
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
//! `damping_std` may be absent or empty. Lines starting with `#` are comments.

use super::ModalTarget;
use crate::modal::Modes;

/// One measured mode as read, before pairing.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredMode {
    pub source: String,
    /// The elastic mode of the model it belongs to, where the table says.
    pub elastic_mode: Option<usize>,
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    pub damping_ratio: Option<f64>,
    pub damping_std: Option<f64>,
}

/// A measured-mode table that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{origin}:{line}: {problem}")]
pub struct MeasuredError {
    pub origin: String,
    pub line: usize,
    pub problem: String,
}

/// Reads a measured-mode table (see the module docs).
pub fn read_csv(text: &str, origin: &str) -> Result<Vec<MeasuredMode>, MeasuredError> {
    let bad = |line: usize, problem: String| MeasuredError {
        origin: origin.to_string(),
        line,
        problem,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (header_line, header) = lines
        .next()
        .ok_or_else(|| bad(1, "no header line (frequency_hz, ...)".into()))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    const KNOWN: [&str; 6] = [
        "source",
        "mode",
        "frequency_hz",
        "frequency_std_hz",
        "damping_ratio",
        "damping_std",
    ];
    if let Some(unknown) = names.iter().find(|n| !KNOWN.contains(n)) {
        return Err(bad(
            header_line,
            format!(
                "unknown column `{unknown}`; the columns are {}",
                KNOWN.join(", ")
            ),
        ));
    }
    let column = |name: &str| names.iter().position(|n| *n == name);
    let frequency =
        column("frequency_hz").ok_or_else(|| bad(header_line, "no frequency_hz column".into()))?;
    let mut modes = Vec::new();
    for (line, text) in lines {
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(bad(
                line,
                format!("{} fields for {} columns", fields.len(), names.len()),
            ));
        }
        let field = |name: &str| column(name).map(|c| fields[c]).filter(|f| !f.is_empty());
        let number = |name: &str| -> Result<Option<f64>, MeasuredError> {
            field(name)
                .map(|f| {
                    f.parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite() && *v >= 0.0)
                        .ok_or_else(|| {
                            bad(
                                line,
                                format!("{name} `{f}` is not a finite non-negative number"),
                            )
                        })
                })
                .transpose()
        };
        let frequency_hz = number("frequency_hz")?
            .filter(|&f| f > 0.0)
            .ok_or_else(|| {
                bad(
                    line,
                    format!("frequency_hz `{}` must be positive", fields[frequency]),
                )
            })?;
        let elastic_mode = field("mode")
            .map(|m| {
                m.parse::<usize>()
                    .ok()
                    .filter(|&m| m >= 1)
                    .ok_or_else(|| bad(line, format!("mode `{m}` is not a 1-based mode index")))
            })
            .transpose()?;
        modes.push(MeasuredMode {
            source: field("source").unwrap_or("table").to_string(),
            elastic_mode,
            frequency_hz,
            frequency_std_hz: number("frequency_std_hz")?.unwrap_or(0.0),
            damping_ratio: number("damping_ratio")?,
            damping_std: number("damping_std")?,
        });
    }
    if modes.is_empty() {
        return Err(bad(
            header_line,
            "no measured modes below the header".into(),
        ));
    }
    Ok(modes)
}

/// Pairs each measured mode with a mode of the model: the one the table names, else
/// the elastic mode nearest in frequency, which must lie within `max_distance_pct`.
/// Measured modes that pair with no model mode are returned apart, with the reason.
pub fn pair(
    measured: &[MeasuredMode],
    modes: &Modes,
    max_distance_pct: f64,
) -> (Vec<ModalTarget>, Vec<(MeasuredMode, String)>) {
    let elastic = modes.len() - modes.rigid_count;
    let mut targets = Vec::new();
    let mut unpaired = Vec::new();
    for m in measured {
        let chosen = match m.elastic_mode {
            Some(e) if e <= elastic => Ok(e),
            Some(e) => Err(format!(
                "mode {e}, but the model has {elastic} elastic modes"
            )),
            None => {
                let nearest = (1..=elastic).min_by(|&a, &b| {
                    let d = |e: usize| {
                        (modes.frequency_hz[modes.rigid_count + e - 1] - m.frequency_hz).abs()
                    };
                    d(a).total_cmp(&d(b))
                });
                match nearest {
                    Some(e) => {
                        let f = modes.frequency_hz[modes.rigid_count + e - 1];
                        let distance = 100.0 * (f / m.frequency_hz - 1.0);
                        if distance.abs() <= max_distance_pct {
                            Ok(e)
                        } else {
                            Err(format!(
                                "the nearest model mode ({e}, {f:.3} Hz) is {distance:+.1} % away, beyond {max_distance_pct} %"
                            ))
                        }
                    }
                    None => Err("the model has no elastic mode".into()),
                }
            }
        };
        match chosen {
            Ok(elastic_mode) => targets.push(ModalTarget {
                source: m.source.clone(),
                elastic_mode,
                frequency_hz: m.frequency_hz,
                frequency_std_hz: m.frequency_std_hz,
                damping_ratio: m.damping_ratio,
                damping_std: m.damping_std,
            }),
            Err(reason) => unpaired.push((m.clone(), reason)),
        }
    }
    (targets, unpaired)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_read_and_its_errors_have_a_line() {
        let text =
            "# survey\nsource,mode,frequency_hz,frequency_std_hz,damping_ratio,damping_std\n\
                    A,1,11.9,0.02,0.02,0.002\nB,,34.5,,,\n";
        let modes = read_csv(text, "m.csv").unwrap();
        assert_eq!(modes.len(), 2);
        assert_eq!(modes[0].elastic_mode, Some(1));
        assert_eq!(modes[1].elastic_mode, None);
        assert_eq!(modes[1].damping_ratio, None);
        assert_eq!(modes[1].frequency_std_hz, 0.0);
        let error = |t: &str| read_csv(t, "m.csv").unwrap_err().to_string();
        assert_eq!(
            error("frequency_hz\n-3\n"),
            "m.csv:2: frequency_hz `-3` is not a finite non-negative number"
        );
        assert!(error("frequency_hz,zeta\n1,2\n").starts_with("m.csv:1: unknown column `zeta`"));
        assert!(error("frequency_hz,mode\n1\n").contains("1 fields for 2 columns"));
        assert!(error("frequency_hz,mode\n1,0\n").contains("not a 1-based mode index"));
        assert!(error("frequency_hz\n").contains("no measured modes"));
        assert!(error("").contains("no header"));
    }
}
