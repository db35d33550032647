//! Measured modes (a modal survey, a test report, another tool's identification) paired
//! with a model's modes. The table they come in is read by the loading layer
//! (`io::measured`).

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
