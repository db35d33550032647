//! A published modal table carried in a spec (`[reference]`), for `beco modes --compare`.

use super::{spec, JointId, Located, Problem};

/// A published table of frequencies and mode-shape components.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceTable {
    pub source: String,
    pub description: Option<String>,
    /// Joints whose components the table gives, in column order.
    pub joints: Vec<JointId>,
    pub frequency_tolerance_pct: f64,
    pub shape_tolerance_pct: f64,
    /// Tolerance on the rows' damping ratios, percent of the ratio (20 unless given).
    pub damping_tolerance_pct: f64,
    pub modes: Vec<ReferenceMode>,
}

/// One row of a published table.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceMode {
    /// 1-based index among the computed elastic modes that this row describes.
    pub elastic_index: usize,
    pub frequency_hz: f64,
    /// What the table literally prints, where it is a misprint of `frequency_hz`.
    pub printed_hz: Option<f64>,
    /// Components at [`ReferenceTable::joints`], unit generalized mass.
    pub shape: Vec<f64>,
    pub note: Option<String>,
    /// The model data cannot reproduce this row; the note says why.
    pub known_discrepancy: bool,
    /// The published components are round-off of zero (a mode in which these joints
    /// do not move); the computed ones must vanish instead of matching.
    pub vanishing: bool,
    /// The mode's damping ratio, where the table gives one (identified modes do).
    pub damping_ratio: Option<f64>,
}

/// The damping tolerance of a table that does not give one, percent of the ratio.
pub const DEFAULT_DAMPING_TOLERANCE_PCT: f64 = 20.0;

pub(super) fn build(
    raw: spec::ReferenceSpec,
    joint_exists: &dyn Fn(JointId) -> bool,
) -> Result<ReferenceTable, Located> {
    let bad = |span, message: String| Err((span, Problem::BadReference(message)));
    for &id in raw.joints.get_ref() {
        if !joint_exists(id) {
            return bad(raw.joints.span(), format!("joint {id} is not in the model"));
        }
    }
    let damping_tolerance_pct = raw
        .damping_tolerance_pct
        .unwrap_or(DEFAULT_DAMPING_TOLERANCE_PCT);
    for (value, name) in [
        (raw.frequency_tolerance_pct, "frequency_tolerance_pct"),
        (raw.shape_tolerance_pct, "shape_tolerance_pct"),
        (damping_tolerance_pct, "damping_tolerance_pct"),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return bad(
                raw.joints.span(),
                format!("{name} must be positive, not {value}"),
            );
        }
    }
    let columns = raw.joints.get_ref().len();
    let mut modes = Vec::with_capacity(raw.modes.len());
    for (row, m) in raw.modes.iter().enumerate() {
        let spec = m.get_ref();
        if spec.shape.len() != columns {
            return bad(
                m.span(),
                format!(
                    "row {} has {} shape values for {} joints",
                    row + 1,
                    spec.shape.len(),
                    columns
                ),
            );
        }
        if !(spec.frequency_hz.is_finite() && spec.frequency_hz > 0.0) {
            return bad(
                m.span(),
                format!("row {} has frequency {}", row + 1, spec.frequency_hz),
            );
        }
        if let Some(zeta) = spec.damping_ratio {
            if !(zeta.is_finite() && zeta >= 0.0) {
                return bad(
                    m.span(),
                    format!("row {} has damping ratio {zeta}", row + 1),
                );
            }
        }
        let elastic_index = spec.mode.unwrap_or(row + 1);
        if elastic_index == 0 {
            return bad(m.span(), "mode indices are 1-based".into());
        }
        modes.push(ReferenceMode {
            elastic_index,
            frequency_hz: spec.frequency_hz,
            printed_hz: spec.printed_hz,
            shape: spec.shape.clone(),
            note: spec.note.clone(),
            known_discrepancy: spec.known_discrepancy,
            vanishing: spec.vanishing,
            damping_ratio: spec.damping_ratio,
        });
    }
    Ok(ReferenceTable {
        source: raw.source,
        description: raw.description,
        joints: raw.joints.into_inner(),
        frequency_tolerance_pct: raw.frequency_tolerance_pct,
        shape_tolerance_pct: raw.shape_tolerance_pct,
        damping_tolerance_pct,
        modes,
    })
}
