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

/// The scalar fields of a `beco.Block`; its values go straight to the caller's buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockHeader {
    pub start_time_ns: i64,
    pub sample_rate_hz: f64,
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

/// The fast path for the common shape `{"value": NUMBER}` (any spacing, `null`, `NaN`,
/// `Infinity` too), in one pass over the bytes. Anything else (other fields, escapes)
/// goes to serde.
fn plain_sample_value(data: &[u8]) -> Option<f64> {
    let mut c = Cursor::new(data);
    c.eat(b'{')?;
    if c.key()? != b"value" {
        return None;
    }
    let value = c.sample()?;
    c.eat(b'}')?;
    c.at_end().then_some(value)
}

/// A `beco.Block` message, checked (a positive, finite rate), its values appended to
/// `values` (NaN for `null` and the non-standard tokens). On an error nothing is appended.
pub fn block_into(data: &[u8], values: &mut Vec<f64>) -> Result<BlockHeader, String> {
    let before = values.len();
    let header = match plain_block_into(data, values) {
        Some(header) => header,
        None => {
            values.truncate(before);
            let block: BlockIn = parse(data)?;
            values.extend(block.values.iter().map(|v| v.unwrap_or(f64::NAN)));
            BlockHeader {
                start_time_ns: block.start_time_ns,
                sample_rate_hz: block.sample_rate_hz,
            }
        }
    };
    let rate = header.sample_rate_hz;
    if !(rate.is_finite() && rate > 0.0) {
        values.truncate(before);
        return Err(format!(
            "sample_rate_hz = {rate} (must be positive and finite)"
        ));
    }
    Ok(header)
}

/// The fast path for a block with exactly the three fields, in any order, plain
/// numbers (or `null`, `NaN`, `Infinity`) in `values`: one pass over the bytes, the
/// numbers parsed by `fast-float2` (correctly rounded, like serde_json's
/// `float_roundtrip`). `None` for anything else (other or repeated fields, escapes, an
/// integer time written as a float), which serde then judges; the caller discards what
/// was appended.
fn plain_block_into(data: &[u8], values: &mut Vec<f64>) -> Option<BlockHeader> {
    let mut c = Cursor::new(data);
    let (mut start, mut rate, mut seen_values) = (None, None, false);
    c.eat(b'{')?;
    loop {
        match c.key()? {
            b"start_time_ns" if start.is_none() => start = Some(c.integer()?),
            b"sample_rate_hz" if rate.is_none() => rate = Some(c.number()?),
            b"values" if !seen_values => {
                c.values_into(values)?;
                seen_values = true;
            }
            _ => return None,
        }
        match c.next_non_space()? {
            b',' => continue,
            b'}' => break,
            _ => return None,
        }
    }
    (seen_values && c.at_end()).then_some(BlockHeader {
        start_time_ns: start?,
        sample_rate_hz: rate?,
    })
}

/// A forward reader over a JSON message's bytes, for the fast paths.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Cursor { bytes, at: 0 }
    }

    fn skip_space(&mut self) {
        while let Some(b' ' | b'\n' | b'\r' | b'\t') = self.bytes.get(self.at) {
            self.at += 1;
        }
    }

    /// The next byte that is not white space, consumed.
    fn next_non_space(&mut self) -> Option<u8> {
        self.skip_space();
        let b = *self.bytes.get(self.at)?;
        self.at += 1;
        Some(b)
    }

    fn eat(&mut self, expected: u8) -> Option<()> {
        (self.next_non_space()? == expected).then_some(())
    }

    fn at_end(&mut self) -> bool {
        self.skip_space();
        self.at == self.bytes.len()
    }

    /// An object key without escapes, and the `:` after it.
    fn key(&mut self) -> Option<&'a [u8]> {
        self.eat(b'"')?;
        let length = self.bytes[self.at..]
            .iter()
            .position(|&b| b == b'"' || b == b'\\')?;
        let key = &self.bytes[self.at..self.at + length];
        if self.bytes[self.at + length] != b'"' {
            return None;
        }
        self.at += length + 1;
        self.eat(b':')?;
        Some(key)
    }

    /// A JSON number (a leading `-` or digit: no `inf`, `nan`, `+` or `.5`).
    fn number(&mut self) -> Option<f64> {
        self.skip_space();
        let rest = &self.bytes[self.at..];
        let digit_at = usize::from(rest.first() == Some(&b'-'));
        if !rest.get(digit_at)?.is_ascii_digit() {
            return None;
        }
        let (value, length) = fast_float2::parse_partial::<f64, _>(rest).ok()?;
        self.at += length;
        Some(value)
    }

    /// An integer in `i64` range, as serde reads `start_time_ns`.
    fn integer(&mut self) -> Option<i64> {
        self.skip_space();
        let rest = &self.bytes[self.at..];
        let negative = rest.first() == Some(&b'-');
        let digits = rest[usize::from(negative)..]
            .iter()
            .take_while(|b| b.is_ascii_digit())
            .count();
        let end = usize::from(negative) + digits;
        if digits == 0 || matches!(rest.get(end), Some(b'.' | b'e' | b'E')) {
            return None;
        }
        let value = std::str::from_utf8(&rest[..end]).ok()?.parse().ok()?;
        self.at += end;
        Some(value)
    }

    /// A sample: a number, or `null` / `NaN` / `Infinity` / `-Infinity` (NaN).
    fn sample(&mut self) -> Option<f64> {
        self.skip_space();
        let rest = &self.bytes[self.at..];
        if rest.first().is_some_and(u8::is_ascii_digit) {
            return self.number();
        }
        for token in [&b"null"[..], b"NaN", b"Infinity", b"-Infinity"] {
            if rest.starts_with(token) {
                self.at += token.len();
                return Some(f64::NAN);
            }
        }
        self.number()
    }

    /// `[sample, ...]`, appended to `values`.
    fn values_into(&mut self, values: &mut Vec<f64>) -> Option<()> {
        self.eat(b'[')?;
        self.skip_space();
        if self.bytes.get(self.at) == Some(&b']') {
            self.at += 1;
            return Some(());
        }
        // A lower bound of the count: every sample takes two bytes with its comma.
        values.reserve((self.bytes.len() - self.at) / 24);
        loop {
            values.push(self.sample()?);
            // The usual separator, right after the number.
            if self.bytes.get(self.at) == Some(&b',') {
                self.at += 1;
                continue;
            }
            match self.next_non_space()? {
                b',' => continue,
                b']' => return Some(()),
                _ => return None,
            }
        }
    }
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

/// Appends the times of samples `0..count` of a block to `times_ns`, each exactly
/// [`block_sample_time_ns`], without the per-sample library call of `f64::round`.
pub fn extend_block_times_ns(
    times_ns: &mut Vec<i64>,
    start_time_ns: i64,
    sample_rate_hz: f64,
    count: usize,
) {
    // Below 2⁵², `x − trunc(x)` is exact, so `trunc(x) + (fraction ≥ ½)` is `round(x)`.
    const EXACT: f64 = 4_503_599_627_370_496.0;
    if count as f64 * 1e9 / sample_rate_hz >= EXACT {
        times_ns.extend((0..count).map(|i| block_sample_time_ns(start_time_ns, sample_rate_hz, i)));
        return;
    }
    // A whole step `s` with `s · rate = 10⁹` exactly (checked by the exact `mul_add`):
    // `i · 10⁹ / rate` is then exactly `i · s`, with no division or rounding per sample.
    // Below 2⁵³ ns, `i · 10⁹` is exact too, so the one rounded division is exact.
    let step = (1e9 / sample_rate_hz).round();
    if step.mul_add(sample_rate_hz, -1e9) == 0.0 && (count as f64) * 1e9 < 2.0 * EXACT {
        let step = step as i64;
        times_ns.extend((0..count as i64).map(|i| start_time_ns.saturating_add(i * step)));
        return;
    }
    times_ns.extend((0..count).map(|i| {
        let x = i as f64 * 1e9 / sample_rate_hz;
        let whole = x as i64;
        let rounded = whole + i64::from(x - whole as f64 >= 0.5);
        start_time_ns.saturating_add(rounded)
    }));
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::strategy::Strategy;

    fn block(data: &[u8]) -> Result<(BlockHeader, Vec<f64>), String> {
        let mut values = vec![-7.0];
        let header = block_into(data, &mut values)?;
        assert_eq!(values.remove(0), -7.0, "appends, keeps what was there");
        Ok((header, values))
    }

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
        assert!(sample_value(br#"{"value": inf}"#).is_err());
        assert!(sample_value(br#"{"value": 1} x"#).is_err());
        let (_, values) = block(
            br#"{"start_time_ns": 5, "sample_rate_hz": 1000, "values": [1, NaN, -Infinity]}"#,
        )
        .unwrap();
        assert_eq!(values[0], 1.0);
        assert!(values[1].is_nan() && values[2].is_nan());
        assert!(block(br#"{"start_time_ns": 5, "sample_rate_hz": 0, "values": []}"#).is_err());
        let (header, values) = block(br#"{"values" : [ 0.30000000000000004,-2e-3 , 7 ],"sample_rate_hz":1e3,"start_time_ns":-4}"#)
            .unwrap();
        assert_eq!(
            (values.as_slice(), header.start_time_ns),
            ([0.1 + 0.2, -2e-3, 7.0].as_slice(), -4)
        );
        assert!(
            block(br#"{"start_time_ns": 5, "sample_rate_hz": 1, "values": [1, "x"]}"#).is_err()
        );
        assert!(block(br#"{"start_time_ns": 5, "sample_rate_hz": 1, "values": [1, .5]}"#).is_err());
        assert!(block(br#"{"start_time_ns": 5.5, "sample_rate_hz": 1, "values": [1]}"#).is_err());
        let (_, empty) =
            block(br#"{"start_time_ns": 5, "sample_rate_hz": 1, "values": []}"#).unwrap();
        assert!(empty.is_empty());
        // Other fields and escapes take serde's path, with the same result.
        let (header, values) = block(
            br#"{"start_time_ns": 5, "note": "a\"b", "sample_rate_hz": 2, "values": [1, null]}"#,
        )
        .unwrap();
        assert_eq!((header.start_time_ns, header.sample_rate_hz), (5, 2.0));
        assert!(values[0] == 1.0 && values[1].is_nan());
    }

    proptest::proptest! {
        /// Oracle: serde_json (`float_roundtrip`) on the same text.
        #[test]
        fn fast_path_reads_as_serde(
            values in proptest::collection::vec(proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL | proptest::num::f64::ZERO, 0..40),
            start in proptest::num::i64::ANY,
            rate in 1e-3f64..1e9,
        ) {
            let text = serde_json::json!({"start_time_ns": start, "sample_rate_hz": rate, "values": values}).to_string();
            let mut out = Vec::new();
            let header = plain_block_into(text.as_bytes(), &mut out).unwrap();
            proptest::prop_assert_eq!(header, BlockHeader { start_time_ns: start, sample_rate_hz: rate });
            proptest::prop_assert_eq!(out, values);
        }

        /// Oracle: `block_sample_time_ns`, sample by sample; rates of any value, and the
        /// ones with a whole step in ns (10⁹ / (2ᵃ 5ᵇ), 10⁹ · 2ᵃ).
        #[test]
        fn block_times_are_exact(
            start in -1_000_000_000_000i64..1_000_000_000_000,
            rate in proptest::prop_oneof![
                1e-3f64..1e9,
                (0i32..10, 0i32..10, -3i32..3).prop_map(|(a, b, c)| {
                    1e9 / (2f64.powi(a) * 5f64.powi(b)) * 2f64.powi(c)
                }),
            ],
            count in 0usize..3000,
        ) {
            let mut fast = Vec::new();
            extend_block_times_ns(&mut fast, start, rate, count);
            let slow: Vec<i64> = (0..count).map(|i| block_sample_time_ns(start, rate, i)).collect();
            proptest::prop_assert_eq!(fast, slow);
        }
    }
}
