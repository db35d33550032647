//! Decoding of the `beco.Sample` and `beco.Block` JSON messages, liberal in what it takes:
//! numbers written as integers or floats, `null` for a missing sample, and the `NaN` /
//! `Infinity` tokens some JSON writers (Python's `json`) emit, all read as non-finite
//! samples (which the channel checks then report).

use serde::{Deserialize, Serialize};

#[derive(Deserialize)]
struct SampleIn {
    /// `None`: no `value` field; `Some(None)`: `"value": null`.
    #[serde(default, deserialize_with = "present")]
    value: Option<Option<f64>>,
}

fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Option<f64>>, D::Error> {
    Option::<f64>::deserialize(d).map(Some)
}

#[derive(Deserialize)]
struct BlockIn {
    start_time_ns: i64,
    sample_rate_hz: f64,
    values: Vec<Option<f64>>,
}

/// A decoded `beco.Block`.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub start_time_ns: i64,
    pub sample_rate_hz: f64,
    pub values: Vec<f64>,
}

#[derive(Serialize)]
pub(crate) struct SampleOut {
    pub value: f64,
}

#[derive(Serialize)]
pub(crate) struct BlockOut<'a> {
    pub start_time_ns: i64,
    pub sample_rate_hz: f64,
    pub values: &'a [f64],
}

/// Parses with serde; on failure, retries once with the non-standard number tokens
/// replaced by `null`.
fn parse<'a, T: Deserialize<'a>>(data: &'a [u8]) -> Result<T, String> {
    match serde_json::from_slice(data) {
        Ok(v) => Ok(v),
        Err(first) => {
            let text = std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))?;
            if !(text.contains("NaN") || text.contains("Infinity")) {
                return Err(first.to_string());
            }
            let cleaned = text
                .replace("-Infinity", "null")
                .replace("Infinity", "null")
                .replace("NaN", "null");
            serde_json::from_str::<serde_json::Value>(&cleaned)
                .and_then(T::deserialize)
                .map_err(|_| first.to_string())
        }
    }
}

/// The value of a `beco.Sample` message (NaN for null or a non-standard token).
pub fn sample_value(data: &[u8]) -> Result<f64, String> {
    if let Some(value) = plain_sample_value(data) {
        return Ok(value);
    }
    match parse::<SampleIn>(data)?.value {
        Some(value) => Ok(value.unwrap_or(f64::NAN)),
        None => Err("no `value` field (not a beco.Sample message)".into()),
    }
}

/// The fast path for the common shape `{"value": NUMBER}` (any spacing): the number is
/// parsed by `str::parse`, correctly rounded like serde_json's `float_roundtrip`. Anything
/// else (other fields, `null`, `NaN`) goes to serde.
fn plain_sample_value(data: &[u8]) -> Option<f64> {
    let text = std::str::from_utf8(data).ok()?.trim();
    let inner = text.strip_prefix('{')?.strip_suffix('}')?.trim_start();
    let number = inner
        .strip_prefix("\"value\"")?
        .trim_start()
        .strip_prefix(':')?
        .trim();
    json_number(number)
}

/// A number token in JSON's form (leading `-` or digit; digits, `.`, exponent), parsed by
/// `str::parse`; `None` for anything else.
fn json_number(token: &str) -> Option<f64> {
    let starts_well = token
        .bytes()
        .next()
        .is_some_and(|b| b == b'-' || b.is_ascii_digit());
    let chars_ok = token
        .bytes()
        .all(|b| b.is_ascii_digit() || b"+-.eE".contains(&b));
    if starts_well && chars_ok {
        token.parse().ok()
    } else {
        None
    }
}

/// A `beco.Block` message, checked: a positive, finite rate.
pub fn block(data: &[u8]) -> Result<Block, String> {
    let block: BlockIn = match plain_block(data) {
        Some(block) => block,
        None => parse(data)?,
    };
    if !(block.sample_rate_hz.is_finite() && block.sample_rate_hz > 0.0) {
        return Err(format!(
            "sample_rate_hz = {} (must be positive and finite)",
            block.sample_rate_hz
        ));
    }
    Ok(Block {
        start_time_ns: block.start_time_ns,
        sample_rate_hz: block.sample_rate_hz,
        values: block
            .values
            .into_iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect(),
    })
}

/// The fast path for a block whose one `"values"` array holds plain numbers (or `null`,
/// `NaN`, `Infinity`): the numbers are parsed by `str::parse` (correctly rounded), the
/// rest of the object by serde with the array emptied. Anything unusual goes to serde.
fn plain_block(data: &[u8]) -> Option<BlockIn> {
    let text = std::str::from_utf8(data).ok()?;
    const KEY: &str = "\"values\"";
    if text.matches(KEY).count() != 1 {
        return None;
    }
    let after_key = text.find(KEY)? + KEY.len();
    let open = after_key + text[after_key..].find('[')?;
    if !text[after_key..open]
        .trim()
        .strip_prefix(':')?
        .trim()
        .is_empty()
    {
        return None;
    }
    let close = open + text[open..].find(']')?;
    let inner = text[open + 1..close].trim();
    let mut values = Vec::with_capacity(inner.len() / 8 + 1);
    if !inner.is_empty() {
        for token in inner.split(',') {
            values.push(match token.trim() {
                "null" | "NaN" | "Infinity" | "-Infinity" => None,
                number => Some(json_number(number)?),
            });
        }
    }
    let rest = format!("{}[]{}", &text[..open], &text[close + 1..]);
    let mut block: BlockIn = serde_json::from_str(&rest).ok()?;
    block.values = values;
    Some(block)
}

/// Which of the two schemas a schemaless JSON message looks like.
pub fn guess_schema(data: &[u8]) -> Option<&'static str> {
    let value: serde_json::Value = serde_json::from_slice(data).ok()?;
    let object = value.as_object()?;
    if object.contains_key("values") && object.contains_key("sample_rate_hz") {
        Some(super::BLOCK_SCHEMA)
    } else if object.contains_key("value") {
        Some(super::SAMPLE_SCHEMA)
    } else {
        None
    }
}

/// The time of sample `index` of a block: `start + round(index · 10⁹ / rate)` ns.
pub fn block_sample_time_ns(start_time_ns: i64, sample_rate_hz: f64, index: usize) -> i64 {
    start_time_ns.saturating_add((index as f64 * 1e9 / sample_rate_hz).round() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn liberal_numbers() {
        assert_eq!(sample_value(br#"{"value": 3}"#).unwrap(), 3.0);
        assert_eq!(
            sample_value(br#"{"value":-1.5e-3,"x":1}"#).unwrap(),
            -1.5e-3
        );
        assert!(sample_value(br#"{"value": NaN}"#).unwrap().is_nan());
        assert!(sample_value(br#"{"value": null}"#).unwrap().is_nan());
        assert!(sample_value(br#"{"v": 1}"#).is_err());
        let b = block(
            br#"{"start_time_ns": 5, "sample_rate_hz": 1000, "values": [1, NaN, -Infinity]}"#,
        )
        .unwrap();
        assert_eq!(b.values[0], 1.0);
        assert!(b.values[1].is_nan() && b.values[2].is_nan());
        assert!(block(br#"{"start_time_ns": 5, "sample_rate_hz": 0, "values": []}"#).is_err());
        let b = block(br#"{"values" : [ 0.30000000000000004,-2e-3 , 7 ],"sample_rate_hz":1e3,"start_time_ns":-4}"#)
            .unwrap();
        assert_eq!(
            (b.values.as_slice(), b.start_time_ns),
            ([0.1 + 0.2, -2e-3, 7.0].as_slice(), -4)
        );
        assert!(
            block(br#"{"start_time_ns": 5, "sample_rate_hz": 1, "values": [1, "x"]}"#).is_err()
        );
        assert!(block(br#"{"start_time_ns": 5, "sample_rate_hz": 1, "values": [1, .5]}"#).is_err());
        let empty = block(br#"{"start_time_ns": 5, "sample_rate_hz": 1, "values": []}"#).unwrap();
        assert!(empty.values.is_empty());
    }
}
