//! Computed modes side by side with a published table ([`ReferenceTable`]).

use super::Modes;
use crate::model::{JointId, Model, ReferenceTable};

/// A component below this fraction of its mode's largest counts as zero.
const VANISHING: f64 = 1e-6;

/// One published row against the computed mode it describes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ComparedMode {
    /// 1-based elastic mode index.
    pub elastic_index: usize,
    pub reference_hz: f64,
    pub printed_hz: Option<f64>,
    /// `None` when the model has fewer elastic modes than the row asks for.
    pub computed_hz: Option<f64>,
    pub frequency_deviation_pct: Option<f64>,
    /// Published components at the table's joints.
    pub reference_shape: Vec<f64>,
    /// Computed components, signed to agree with the published ones (the sign of a
    /// mode is arbitrary; the one that best matches the row is taken).
    pub computed_shape: Vec<f64>,
    /// `(computed − published) / |published|`, per cent, per joint.
    pub shape_deviation_pct: Vec<f64>,
    pub frequency_within: bool,
    pub shape_within: bool,
    /// The row's damping ratio, the model's for the mode, and their deviation in per
    /// cent of the row's, where the row gives one.
    pub reference_zeta: Option<f64>,
    pub computed_zeta: Option<f64>,
    pub damping_deviation_pct: Option<f64>,
    /// Within the table's damping tolerance (true when the row gives no damping).
    pub damping_within: bool,
    pub known_discrepancy: bool,
    /// The row's components are round-off of zero; the computed ones were checked to
    /// vanish (below 1e-6 of the mode's largest joint component).
    pub vanishing: bool,
    pub note: Option<String>,
}

impl ComparedMode {
    /// Whether the row is reproduced within both tolerances.
    pub fn within(&self) -> bool {
        self.frequency_within && self.shape_within && self.damping_within
    }
}

/// A whole table compared.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Comparison {
    pub source: String,
    pub joints: Vec<JointId>,
    pub frequency_tolerance_pct: f64,
    pub shape_tolerance_pct: f64,
    pub damping_tolerance_pct: f64,
    pub rows: Vec<ComparedMode>,
}

/// Compares `modes` of `model` with its reference table.
pub fn compare(model: &Model, modes: &Modes, table: &ReferenceTable) -> Comparison {
    let rows_of_joints: Vec<usize> = table
        .joints
        .iter()
        .map(|&id| {
            model
                .joint_index(id)
                .expect("reference joints are validated")
        })
        .collect();
    let rows = table
        .modes
        .iter()
        .map(|row| {
            let r = modes.rigid_count + row.elastic_index - 1;
            let computed = (r < modes.len()).then_some(r);
            let computed_hz = computed.map(|r| modes.frequency_hz[r]);
            let raw: Vec<f64> = computed.map_or_else(Vec::new, |r| {
                rows_of_joints
                    .iter()
                    .map(|&j| modes.component(r, j))
                    .collect()
            });
            let dot: f64 = raw.iter().zip(&row.shape).map(|(a, b)| a * b).sum();
            let sign = if dot < 0.0 { -1.0 } else { 1.0 };
            let computed_shape: Vec<f64> = raw.iter().map(|x| sign * x).collect();
            let shape_deviation_pct: Vec<f64> = computed_shape
                .iter()
                .zip(&row.shape)
                .map(|(c, p)| 100.0 * (c - p) / p.abs())
                .collect();
            let largest = computed.map_or(0.0, |r| {
                // Over every degree of freedom: in a mode where the joints stand still,
                // the components' modal coordinates carry the motion.
                (0..modes.shapes.nrows())
                    .map(|j| modes.shapes[(j, r)].abs())
                    .fold(0.0, f64::max)
            });
            let shape_within = computed.is_some()
                && if row.vanishing {
                    computed_shape
                        .iter()
                        .all(|c| c.abs() <= VANISHING * largest)
                } else {
                    shape_deviation_pct
                        .iter()
                        .all(|d| d.abs() <= table.shape_tolerance_pct)
                };
            let frequency_deviation_pct =
                computed_hz.map(|f| 100.0 * (f - row.frequency_hz) / row.frequency_hz);
            let computed_zeta = row
                .damping_ratio
                .and(computed)
                .map(|_| model.damping().zeta(row.elastic_index));
            let damping_deviation_pct = row
                .damping_ratio
                .zip(computed_zeta)
                .map(|(table, model)| 100.0 * (model - table) / table.max(f64::MIN_POSITIVE));
            ComparedMode {
                elastic_index: row.elastic_index,
                reference_hz: row.frequency_hz,
                printed_hz: row.printed_hz,
                computed_hz,
                frequency_deviation_pct,
                reference_shape: row.shape.clone(),
                shape_within,
                computed_shape,
                shape_deviation_pct,
                frequency_within: frequency_deviation_pct
                    .is_some_and(|d| d.abs() <= table.frequency_tolerance_pct),
                reference_zeta: row.damping_ratio,
                computed_zeta,
                damping_within: row.damping_ratio.is_none()
                    || damping_deviation_pct
                        .is_some_and(|d| d.abs() <= table.damping_tolerance_pct),
                damping_deviation_pct,
                known_discrepancy: row.known_discrepancy,
                vanishing: row.vanishing,
                note: row.note.clone(),
            }
        })
        .collect();
    Comparison {
        source: table.source.clone(),
        joints: table.joints.clone(),
        frequency_tolerance_pct: table.frequency_tolerance_pct,
        shape_tolerance_pct: table.shape_tolerance_pct,
        damping_tolerance_pct: table.damping_tolerance_pct,
        rows,
    }
}
