//! The updated spec, written as an edit of the original text (`toml_edit`): the
//! original's layout, order and comments stay; the updated values are replaced in
//! place; the measured modes become its `[reference]` table (so `beco modes --compare`
//! shows the match); an `[update]` table records where it came from and the posterior.

use super::{ModeMatch, Update};
use crate::model::{Damping, JointId, Model, Parameter, RecordHash};
use std::collections::BTreeMap;
use toml_edit::{Array, ArrayOfTables, DocumentMut, InlineTable, Item, Table, Value};

/// Where an update came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Provenance {
    /// `beco VERSION`.
    pub by: String,
    /// `YYYY-MM-DD`, UTC.
    pub date: String,
    /// The spec the update started from, as given, and the SHA-256 of its text.
    pub from_spec: String,
    pub from_spec_sha256: String,
    pub records: Vec<RecordHash>,
}

/// The reference table's frequency tolerance, percent: the frequency match asked of an
/// updated model.
pub const REFERENCE_FREQUENCY_TOLERANCE_PCT: f64 = 0.5;
/// Its damping tolerance, percent of the ratio.
pub const REFERENCE_DAMPING_TOLERANCE_PCT: f64 = 20.0;

/// What went wrong writing the updated spec.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{origin}: the spec text does not parse as TOML: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: {message}")]
    Layout { origin: String, message: String },
}

/// One measured mode pooled over its measurements (flights).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PooledMode {
    /// Elastic index in the updated model.
    pub elastic_mode: usize,
    /// Inverse-variance weighted mean and its σ, Hz.
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    /// Standard deviation of the measurements about their mean (0 for one), Hz.
    pub spread_hz: f64,
    pub damping_ratio: Option<f64>,
    pub damping_std: Option<f64>,
    pub sources: Vec<String>,
}

/// The measured modes of an update pooled per mode (in the updated model's order).
pub fn pooled_modes(matches: &[ModeMatch]) -> Vec<PooledMode> {
    let mut by_mode: BTreeMap<usize, Vec<&ModeMatch>> = BTreeMap::new();
    for m in matches {
        by_mode.entry(m.elastic_mode_after).or_default().push(m);
    }
    by_mode
        .into_iter()
        .map(|(elastic_mode, group)| {
            let (frequency_hz, frequency_std_hz) = weighted_mean(
                group
                    .iter()
                    .map(|m| (m.measured_hz, m.measured_std_hz.max(1e-12 * m.measured_hz))),
            )
            .unwrap_or((f64::NAN, f64::NAN));
            let spread_hz = spread(group.iter().map(|m| m.measured_hz));
            let damping = weighted_mean(group.iter().filter_map(|m| {
                m.measured_zeta.map(|z| {
                    (
                        z,
                        m.measured_zeta_std.unwrap_or(0.0).max(1e-6 * z.max(1e-9)),
                    )
                })
            }));
            PooledMode {
                elastic_mode,
                frequency_hz,
                frequency_std_hz,
                spread_hz,
                damping_ratio: damping.map(|d| d.0),
                damping_std: damping.map(|d| d.1),
                sources: group.iter().map(|m| m.source.clone()).collect(),
            }
        })
        .collect()
}

/// Inverse-variance weighted mean of `(value, σ)` and its σ.
fn weighted_mean(values: impl Iterator<Item = (f64, f64)>) -> Option<(f64, f64)> {
    let (mut sum, mut weights) = (0.0, 0.0);
    for (v, s) in values {
        let w = 1.0 / (s * s);
        sum += w * v;
        weights += w;
    }
    (weights > 0.0).then(|| (sum / weights, weights.sqrt().recip()))
}

/// Sample standard deviation (0 for fewer than two values).
fn spread(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = values.clone().count();
    if n < 2 {
        return 0.0;
    }
    let mean = values.clone().sum::<f64>() / n as f64;
    (values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
}

/// `value` with ten significant digits at most, as TOML floats: plain decimals from
/// 10⁻³ up to 10⁷ (`0.02`, `11.932`), a mantissa and exponent otherwise (`8.092e7`).
pub fn format_value(value: f64) -> String {
    let rounded: f64 = format!("{value:.9e}").parse().unwrap_or(value);
    let magnitude = rounded.abs();
    if magnitude == 0.0 || (1e-3..1e7).contains(&magnitude) {
        let text = rounded.to_string();
        return if text.contains('.') {
            text
        } else {
            format!("{text}.0")
        };
    }
    let text = format!("{rounded:e}");
    match text.split_once('e') {
        Some((mantissa, exponent)) if !mantissa.contains('.') => format!("{mantissa}.0e{exponent}"),
        _ => text,
    }
}

fn number(value: f64) -> Value {
    format_value(value)
        .parse::<Value>()
        .unwrap_or_else(|_| Value::from(value))
}

/// Replaces the value in `slot`, keeping its decoration (the space before it, a
/// trailing comment).
fn replace(slot: &mut Value, value: Value) {
    let decor = slot.decor().clone();
    *slot = value;
    *slot.decor_mut() = decor;
}

/// The updated spec text: `original_text` (the text `original` was parsed from) with
/// the update's values, the pooled measured modes as `[reference]`, and `[update]`.
pub fn updated_spec(
    original_text: &str,
    original: &Model,
    update: &Update,
    provenance: &Provenance,
) -> Result<String, WriteError> {
    let origin = original.origin().to_string();
    let mut doc: DocumentMut =
        original_text
            .parse()
            .map_err(|e: toml_edit::TomlError| WriteError::Parse {
                origin: origin.clone(),
                message: e.message().to_string(),
            })?;
    let layout = |message: String| WriteError::Layout {
        origin: origin.clone(),
        message,
    };
    let updated = &update.model;
    for p in &update.parameters {
        match p.parameter {
            Parameter::Stiffness(s) => {
                let spring = &original.springs()[s];
                let ids = (
                    original.joints()[spring.a].id,
                    original.joints()[spring.b].id,
                );
                set_in_entries(&mut doc, "springs", "k", number(p.after), |entry| {
                    between(entry) == Some(ids) || between(entry) == Some((ids.1, ids.0))
                })
                .ok_or_else(|| {
                    layout(format!(
                        "spring {}-{} is not among the spec's own [[springs]] (is it a component's?)",
                        ids.0, ids.1
                    ))
                })?;
            }
            Parameter::Inertia(j) => {
                let id = original.joints()[j].id;
                set_in_entries(&mut doc, "joints", "inertia", number(p.after), |entry| {
                    integer(entry, "id") == Some(i64::from(id.number()))
                })
                .ok_or_else(|| {
                    layout(format!("joint {id} is not among the spec's own [[joints]]"))
                })?;
            }
            Parameter::DampingUniform | Parameter::DampingMode(_) => {}
        }
    }
    if updated.damping() != original.damping() {
        write_damping(&mut doc, updated.damping());
    }
    let name = format!(
        "{} (updated from {} record{})",
        original.name(),
        provenance.records.len(),
        if provenance.records.len() == 1 {
            ""
        } else {
            "s"
        }
    );
    if let Some(slot) = doc.get_mut("name").and_then(Item::as_value_mut) {
        replace(slot, Value::from(name));
    }
    prepend_comment(&mut doc, provenance);
    doc.remove("reference");
    doc.remove("update");
    doc.insert("reference", Item::Table(reference_table(update)));
    doc.insert(
        "update",
        Item::Table(update_table(original, update, provenance)),
    );
    Ok(doc.to_string())
}

/// Sets `key` to `value` in the entry of the array `array` (inline tables or an array
/// of tables) that `matches`; `None` when no entry does.
fn set_in_entries(
    doc: &mut DocumentMut,
    array: &str,
    key: &str,
    value: Value,
    matches: impl Fn(&dyn TableLike) -> bool,
) -> Option<()> {
    match doc.get_mut(array)? {
        Item::Value(Value::Array(entries)) => {
            for entry in entries.iter_mut() {
                if let Some(table) = entry.as_inline_table_mut() {
                    if matches(&*table) {
                        replace(table.get_mut(key)?, value);
                        return Some(());
                    }
                }
            }
            None
        }
        Item::ArrayOfTables(tables) => {
            for table in tables.iter_mut() {
                if matches(&*table) {
                    replace(table.get_mut(key)?.as_value_mut()?, value);
                    return Some(());
                }
            }
            None
        }
        _ => None,
    }
}

/// Reading keys of an inline table or a table alike.
trait TableLike {
    fn value(&self, key: &str) -> Option<&Value>;
}

impl TableLike for InlineTable {
    fn value(&self, key: &str) -> Option<&Value> {
        self.get(key)
    }
}

impl TableLike for Table {
    fn value(&self, key: &str) -> Option<&Value> {
        self.get(key).and_then(Item::as_value)
    }
}

fn integer(entry: &dyn TableLike, key: &str) -> Option<i64> {
    entry.value(key).and_then(Value::as_integer)
}

fn between(entry: &dyn TableLike) -> Option<(JointId, JointId)> {
    let pair = entry.value("between")?.as_array()?;
    let id = |i: usize| {
        pair.get(i)
            .and_then(Value::as_integer)
            .and_then(|v| u32::try_from(v).ok())
            .map(JointId::new)
    };
    Some((id(0)?, id(1)?))
}

/// `[damping]` with the updated default ratio and per-mode ratios (the per-mode list
/// keeps its form: `[[damping.modes]]` tables or an inline array).
fn write_damping(doc: &mut DocumentMut, damping: &Damping) {
    if !doc.contains_table("damping") {
        doc.insert("damping", Item::Table(Table::new()));
    }
    let Some(table) = doc.get_mut("damping").and_then(Item::as_table_mut) else {
        return;
    };
    match table.get_mut("default_zeta").and_then(Item::as_value_mut) {
        Some(slot) => replace(slot, number(damping.default_zeta)),
        None => {
            table.insert("default_zeta", Item::Value(number(damping.default_zeta)));
        }
    }
    let inline = matches!(table.get("modes"), Some(Item::Value(_)));
    table.remove("modes");
    if damping.per_mode.is_empty() {
        return;
    }
    let entry = |mode: usize, zeta: f64| {
        let mut t = InlineTable::new();
        t.insert("mode", Value::from(mode as i64));
        t.insert("zeta", number(zeta));
        t
    };
    if inline {
        let mut array = Array::new();
        for (&mode, &zeta) in &damping.per_mode {
            array.push(entry(mode, zeta));
        }
        table.insert("modes", Item::Value(Value::Array(array)));
    } else {
        let mut tables = ArrayOfTables::new();
        for (&mode, &zeta) in &damping.per_mode {
            tables.push(entry(mode, zeta).into_table());
        }
        table.insert("modes", Item::ArrayOfTables(tables));
    }
}

/// A comment at the top of the file saying that it was updated, and from what.
fn prepend_comment(doc: &mut DocumentMut, provenance: &Provenance) {
    let records: Vec<&str> = provenance.records.iter().map(|r| r.path.as_str()).collect();
    let comment = format!(
        "# Updated by {} on {} from {} and the record(s) {}; what changed, the measured modes\n\
         # and the posterior are in [update] and [reference] at the end.\n#\n",
        provenance.by,
        provenance.date,
        provenance.from_spec,
        records.join(", ")
    );
    if let Some(mut key) = doc.as_table_mut().key_mut("name") {
        let decor = key.leaf_decor_mut();
        let old = decor
            .prefix()
            .and_then(|p| p.as_str())
            .unwrap_or("")
            .to_string();
        decor.set_prefix(format!("{comment}{old}"));
    }
}

fn reference_table(update: &Update) -> Table {
    let mut table = Table::new();
    table.decor_mut().set_prefix(
        "\n# The modes measured in the records (pooled over them), against which this model was updated.\n",
    );
    let pooled = pooled_modes(&update.matches);
    table.insert(
        "source",
        toml_edit::value("flight records, identified and pooled by beco update"),
    );
    table.insert(
        "description",
        toml_edit::value(
            "Identified frequencies and damping ratios, inverse-variance weighted over the records; no shapes (the records see one joint).",
        ),
    );
    table.insert("joints", toml_edit::value(Array::new()));
    table.insert(
        "frequency_tolerance_pct",
        Item::Value(number(REFERENCE_FREQUENCY_TOLERANCE_PCT)),
    );
    table.insert("shape_tolerance_pct", Item::Value(number(5.0)));
    table.insert(
        "damping_tolerance_pct",
        Item::Value(number(REFERENCE_DAMPING_TOLERANCE_PCT)),
    );
    let mut modes = ArrayOfTables::new();
    for m in &pooled {
        let mut row = Table::new();
        row.insert("mode", toml_edit::value(m.elastic_mode as i64));
        row.insert("frequency_hz", Item::Value(number(m.frequency_hz)));
        row.insert("shape", toml_edit::value(Array::new()));
        if let Some(zeta) = m.damping_ratio {
            row.insert("damping_ratio", Item::Value(number(zeta)));
        }
        let mut note = format!(
            "{} record(s) ({}): {:.4} ± {:.4} Hz",
            m.sources.len(),
            m.sources.join(", "),
            m.frequency_hz,
            m.frequency_std_hz
        );
        if m.sources.len() > 1 {
            note += &format!(", spread {:.4} Hz", m.spread_hz);
        }
        if let (Some(z), Some(s)) = (m.damping_ratio, m.damping_std) {
            note += &format!("; damping ratio {z:.4} ± {s:.4}");
        }
        row.insert("note", toml_edit::value(note));
        modes.push(row);
    }
    table.insert("modes", Item::ArrayOfTables(modes));
    table
}

fn update_table(original: &Model, update: &Update, provenance: &Provenance) -> Table {
    let mut table = Table::new();
    table.decor_mut().set_prefix(
        "\n# Written by `beco update`: provenance, and the posterior of each updated parameter\n\
         # (log-normal 1σ in percent about the value above; correlations in the same order).\n",
    );
    table.insert("by", toml_edit::value(provenance.by.as_str()));
    table.insert("date", toml_edit::value(provenance.date.as_str()));
    table.insert("from_spec", toml_edit::value(provenance.from_spec.as_str()));
    table.insert(
        "from_spec_sha256",
        toml_edit::value(provenance.from_spec_sha256.as_str()),
    );
    let varied =
        |damping: fn(&Parameter) -> bool| update.parameters.iter().any(|p| damping(&p.parameter));
    let damping = if varied(|p| matches!(p, Parameter::DampingMode(_))) {
        "per-mode"
    } else if varied(|p| *p == Parameter::DampingUniform) {
        "uniform"
    } else {
        "none"
    };
    table.insert("damping", toml_edit::value(damping));
    table.insert("chi2_before", Item::Value(number(update.chi2_before)));
    table.insert("chi2_after", Item::Value(number(update.chi2_after)));
    table.insert("data_count", toml_edit::value(update.data_count as i64));
    table.insert("variance_scale", Item::Value(number(update.variance_scale)));
    let mut records = Array::new();
    for r in &provenance.records {
        let mut t = InlineTable::new();
        t.insert("path", Value::from(r.path.as_str()));
        t.insert("sha256", Value::from(r.sha256.as_str()));
        records.push(t);
    }
    multiline(&mut records);
    table.insert("records", toml_edit::value(records));
    let mut parameters = Array::new();
    for p in &update.parameters {
        let mut t = InlineTable::new();
        t.insert("name", Value::from(p.name.as_str()));
        match p.parameter {
            Parameter::Stiffness(s) => {
                let spring = &original.springs()[s];
                let mut pair = Array::new();
                pair.push(i64::from(original.joints()[spring.a].id.number()));
                pair.push(i64::from(original.joints()[spring.b].id.number()));
                t.insert("spring", Value::Array(pair));
            }
            Parameter::Inertia(j) => {
                t.insert(
                    "inertia",
                    Value::from(i64::from(original.joints()[j].id.number())),
                );
            }
            Parameter::DampingUniform => {
                t.insert("damping", Value::from("uniform"));
            }
            Parameter::DampingMode(e) => {
                let moved = update.mode_map.get(e - 1).copied().unwrap_or(e);
                t.insert("damping_mode", Value::from(moved as i64));
            }
        }
        t.insert("before", number(p.before));
        t.insert("after", number(p.after));
        t.insert("prior_sigma_pct", number(p.prior_sigma_pct));
        t.insert("sigma_pct", number(p.posterior_sigma_pct));
        t.insert("seen", Value::from(p.seen));
        parameters.push(t);
    }
    multiline(&mut parameters);
    table.insert("parameters", toml_edit::value(parameters));
    let mut correlation = Array::new();
    let c = &update.correlation;
    for (i, row) in c.iter().enumerate() {
        let mut r = Array::new();
        for (j, value) in row.iter().enumerate() {
            // Symmetric to the last bit, rounded to 6 decimals.
            r.push(number((0.5 * (value + c[j][i]) * 1e6).round() / 1e6));
        }
        correlation.push(r);
    }
    multiline(&mut correlation);
    table.insert("correlation", toml_edit::value(correlation));
    table
}

/// One element per line, indented, with a trailing comma.
fn multiline(array: &mut Array) {
    for value in array.iter_mut() {
        value.decor_mut().set_prefix("\n  ");
    }
    array.set_trailing("\n");
    array.set_trailing_comma(true);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_keep_ten_digits_and_drop_trailing_zeros() {
        assert_eq!(format_value(8.092e7), "8.092e7");
        assert_eq!(format_value(0.02), "0.02");
        assert_eq!(format_value(1.0), "1.0");
        assert_eq!(format_value(-0.25), "-0.25");
        assert_eq!(format_value(2e-5), "2.0e-5");
        assert_eq!(format_value(1.943112895123e-2), "0.01943112895");
        let x = 80_916_381.234_567_9;
        let back: f64 = format_value(x).parse().unwrap();
        assert!((back / x - 1.0).abs() < 1e-9);
    }

    #[test]
    fn pooled_means_are_inverse_variance_weighted() {
        let (mean, sigma) = weighted_mean([(10.0, 1.0), (12.0, 1.0)].into_iter()).unwrap();
        assert_eq!((mean, sigma), (11.0, 1.0 / 2f64.sqrt()));
        assert!((spread([10.0, 12.0].into_iter()) - 2f64.sqrt()).abs() < 1e-15);
    }
}
