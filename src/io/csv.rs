//! The one CSV dialect of beco, read and written here: records (`time_s,...`), torque
//! histories, batch manifests, and every table beco writes.
//!
//! Reading: a byte-order mark is skipped, lines end in `\n` or `\r\n`, blank lines are
//! skipped (and, when asked, lines starting with `#`), cells are separated by commas and
//! trimmed, `"` quotes a cell (`""` inside quotes is a quote). Rows are read one at a
//! time into reused buffers, so a record of any length streams. Rows of plain numbers
//! can be parsed straight from the input's buffer ([`Reader::next_numbers`]), which is
//! what makes a 10⁶-row record read in tens of milliseconds.
//!
//! Writing: one header line, then one line per row; numbers in the shortest form that
//! reads back to the same `f64` (`{:?}`), text quoted only when it needs to be.

use std::fmt::Write as _;
use std::io::{self, BufRead};

/// A streaming CSV reader over lines of `input`.
#[derive(Debug)]
pub struct Reader<R> {
    input: R,
    comments: bool,
    line: Vec<u8>,
    number: usize,
    text: String,
    cells: Vec<(usize, usize)>,
}

/// One row: its line number (from 1) and its cells.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    pub line: usize,
    text: &'a str,
    cells: &'a [(usize, usize)],
}

impl<'a> Row<'a> {
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Cell `i`, trimmed and unquoted.
    pub fn get(&self, i: usize) -> Option<&'a str> {
        self.cells.get(i).map(|&(a, b)| &self.text[a..b])
    }

    pub fn iter(&self) -> impl Iterator<Item = &'a str> + 'a {
        let text = self.text;
        self.cells.iter().map(move |&(a, b)| &text[a..b])
    }
}

impl<R: BufRead> Reader<R> {
    pub fn new(input: R) -> Reader<R> {
        Reader {
            input,
            comments: false,
            line: Vec::new(),
            number: 0,
            text: String::new(),
            cells: Vec::new(),
        }
    }

    /// Skips lines whose first non-blank character is `#`.
    pub fn skip_comments(mut self) -> Reader<R> {
        self.comments = true;
        self
    }

    /// The number of the last line read (0 before the first).
    pub fn line_number(&self) -> usize {
        self.number
    }

    /// The next line when it is a row of plain numbers (`1.5, -2e-3,7` — ASCII blanks
    /// around cells, `\n` or `\r\n` at the end), parsed in place from the input's buffer
    /// into `values` (cleared first) with no copy; its line number. `None` when the next
    /// line is anything else (blank, a comment, text, quotes, a line that crosses the
    /// end of the buffer, the end of the input): nothing is consumed, and
    /// [`Reader::next_row`] reads it. The numbers are the ones `str::parse::<f64>` gives
    /// for the same cells (`fast-float2` rounds correctly too).
    pub fn next_numbers(&mut self, values: &mut Vec<f64>) -> io::Result<Option<usize>> {
        values.clear();
        let buffer = self.input.fill_buf()?;
        let Some(length) = numbers(buffer, values) else {
            values.clear();
            return Ok(None);
        };
        self.input.consume(length);
        self.number += 1;
        Ok(Some(self.number))
    }

    /// The next row that is not blank (nor a comment, when skipped); `None` at the end.
    /// A line that is not UTF-8 is an [`io::ErrorKind::InvalidData`] error naming it.
    pub fn next_row(&mut self) -> io::Result<Option<Row<'_>>> {
        loop {
            self.line.clear();
            if self.input.read_until(b'\n', &mut self.line)? == 0 {
                return Ok(None);
            }
            self.number += 1;
            while let Some(b'\n' | b'\r') = self.line.last() {
                self.line.pop();
            }
            let mut bytes = self.line.as_slice();
            if self.number == 1 {
                bytes = bytes.strip_prefix("\u{feff}".as_bytes()).unwrap_or(bytes);
            }
            let line = std::str::from_utf8(bytes).map_err(|_| {
                let problem = format!("line {}: not UTF-8 text", self.number);
                io::Error::new(io::ErrorKind::InvalidData, problem)
            })?;
            let content = line.trim();
            if content.is_empty() || (self.comments && content.starts_with('#')) {
                continue;
            }
            split(line, &mut self.text, &mut self.cells);
            return Ok(Some(Row {
                line: self.number,
                text: &self.text,
                cells: &self.cells,
            }));
        }
    }
}

/// Parses one line `number (, number)* [\r]\n` (ASCII blanks around each number) at the
/// start of `bytes` into `values`; the line's length with its end, or `None` when the
/// line is not that or does not end within `bytes`.
fn numbers(bytes: &[u8], values: &mut Vec<f64>) -> Option<usize> {
    let blanks = |at: usize| {
        at + bytes[at..]
            .iter()
            .take_while(|&&b| b == b' ' || b == b'\t')
            .count()
    };
    let mut at = 0;
    loop {
        at = blanks(at);
        let (value, length) = fast_float2::parse_partial::<f64, _>(&bytes[at..]).ok()?;
        values.push(value);
        at = blanks(at + length);
        match *bytes.get(at)? {
            b',' => at += 1,
            b'\n' => return Some(at + 1),
            b'\r' if bytes.get(at + 1) == Some(&b'\n') => return Some(at + 2),
            _ => return None,
        }
    }
}

/// Splits `line` into trimmed, unquoted cells: their text in `text`, their ranges in
/// `cells`.
fn split(line: &str, text: &mut String, cells: &mut Vec<(usize, usize)>) {
    text.clear();
    cells.clear();
    if !line.contains('"') {
        text.push_str(line);
        let mut start = 0;
        for cell in line.split(',') {
            let lead = cell.len() - cell.trim_start().len();
            let a = start + lead;
            cells.push((a, a + cell.trim().len()));
            start += cell.len() + 1;
        }
        return;
    }
    // Blanks outside quotes at a cell's edges are dropped; inside quotes they count.
    let mut chars = line.chars().peekable();
    let (mut quoted, mut began) = (false, false);
    let (mut start, mut end) = (0, 0);
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                text.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => {
                cells.push((start, end.max(start)));
                (start, end, began) = (text.len(), text.len(), false);
                continue;
            }
            (c, false) if c.is_whitespace() => {
                if began {
                    text.push(c);
                }
                continue;
            }
            _ => text.push(c),
        }
        began = true;
        end = text.len();
    }
    cells.push((start, end.max(start)));
}

/// The cells of one line (for a line already in hand, such as a header).
pub fn fields(line: &str) -> Vec<String> {
    let (mut text, mut cells) = (String::new(), Vec::new());
    split(line, &mut text, &mut cells);
    cells.iter().map(|&(a, b)| text[a..b].to_string()).collect()
}

/// `text` as a cell: quoted when it holds a comma, a quote, a line break or edge
/// blanks (which a reader trims), else as it is.
pub fn quote(text: &str) -> std::borrow::Cow<'_, str> {
    if text.contains([',', '"', '\n', '\r']) || text.trim() != text {
        format!("\"{}\"", text.replace('"', "\"\"")).into()
    } else {
        text.into()
    }
}

/// Builds CSV text: the header, then rows cell by cell.
#[derive(Debug, Clone)]
pub struct Writer {
    text: String,
    fresh: bool,
}

impl Writer {
    /// A table with these column names.
    pub fn new<S: AsRef<str>>(header: impl IntoIterator<Item = S>) -> Writer {
        let mut writer = Writer {
            text: String::new(),
            fresh: true,
        };
        for name in header {
            writer.text(name.as_ref());
        }
        writer.end_row();
        writer
    }

    fn separate(&mut self) {
        if !self.fresh {
            self.text.push(',');
        }
        self.fresh = false;
    }

    /// A text cell, quoted when needed.
    pub fn text(&mut self, text: &str) -> &mut Writer {
        self.separate();
        self.text.push_str(&quote(text));
        self
    }

    /// A number, in the shortest form that reads back to the same `f64`.
    pub fn number(&mut self, value: f64) -> &mut Writer {
        self.separate();
        push_number(&mut self.text, value);
        self
    }

    /// A number, or an empty cell.
    pub fn optional(&mut self, value: Option<f64>) -> &mut Writer {
        match value {
            Some(v) => self.number(v),
            None => self.text(""),
        }
    }

    /// A value as it displays (integers, booleans, exact times).
    pub fn value(&mut self, value: impl std::fmt::Display) -> &mut Writer {
        self.separate();
        let _ = write!(self.text, "{value}");
        self
    }

    /// Room for `additional` more bytes of text.
    pub fn reserve(&mut self, additional: usize) {
        self.text.reserve(additional);
    }

    pub fn end_row(&mut self) {
        self.text.push('\n');
        self.fresh = true;
    }

    pub fn finish(self) -> String {
        self.text
    }
}

/// Appends `value` exactly as `{value:?}` writes it (the shortest digits that read back
/// to the same `f64`; fixed notation with at least one decimal from 10⁻⁴ up to 10¹⁶,
/// else `d.ddde±N` without a `+`), the digits from `zmij`, several times faster than
/// `core::fmt`'s: writing numbers was the largest share of a batch record's output.
pub fn push_number(text: &mut String, value: f64) {
    if !value.is_finite() {
        let _ = write!(text, "{value:?}");
        return;
    }
    let mut buffer = zmij::Buffer::new();
    // The significant digits, and where the point goes: |value| = 0.DIGITS × 10^point
    // (zmij writes `-`, digits, an optional `.` and digits, an optional `e` exponent).
    let mut digits = [0u8; 40];
    let (mut count, mut point, mut fraction) = (0, 0i32, false);
    let mut printed = buffer.format_finite(value).as_bytes().iter();
    while let Some(&b) = printed.next() {
        match b {
            b'0'..=b'9' => {
                point += i32::from(!fraction);
                if count == 0 && b == b'0' {
                    point -= 1; // a leading zero
                } else if count < digits.len() {
                    digits[count] = b;
                    count += 1;
                }
            }
            b'.' => fraction = true,
            b'e' => {
                point += exponent(printed.as_slice());
                break;
            }
            _ => {}
        }
    }
    while count > 0 && digits[count - 1] == b'0' {
        count -= 1;
    }
    if count == 0 || may_be_a_tie(value, count) {
        let _ = write!(text, "{value:?}");
        return;
    }
    if value.is_sign_negative() {
        text.push('-');
    }
    let digits = std::str::from_utf8(&digits[..count]).unwrap_or_default();
    let scientific = point - 1;
    if !(-4..16).contains(&scientific) {
        text.push_str(&digits[..1]);
        if count > 1 {
            text.push('.');
            text.push_str(&digits[1..]);
        }
        text.push('e');
        if scientific < 0 {
            text.push('-');
        }
        push_digits(text, scientific.unsigned_abs());
    } else if point <= 0 {
        text.push_str("0.");
        text.extend(std::iter::repeat_n('0', point.unsigned_abs() as usize));
        text.push_str(digits);
    } else if point as usize >= count {
        text.push_str(digits);
        text.extend(std::iter::repeat_n('0', point as usize - count));
        text.push_str(".0");
    } else {
        text.push_str(&digits[..point as usize]);
        text.push('.');
        text.push_str(&digits[point as usize..]);
    }
}

/// The decimal exponent zmij writes after its `e` (0 if it is not one).
fn exponent(text: &[u8]) -> i32 {
    let (sign, digits) = match text.split_first() {
        Some((b'-', rest)) => (-1, rest),
        Some((b'+', rest)) => (1, rest),
        _ => (1, text),
    };
    let mut magnitude = 0i32;
    for &b in digits {
        if !b.is_ascii_digit() || magnitude > 100_000 {
            return 0;
        }
        magnitude = 10 * magnitude + i32::from(b - b'0');
    }
    sign * magnitude
}

/// The decimal digits of `value` (an exponent: at most three).
fn push_digits(text: &mut String, value: u32) {
    let mut buffer = [0u8; 10];
    let mut at = buffer.len();
    let mut rest = value;
    loop {
        at -= 1;
        buffer[at] = b'0' + (rest % 10) as u8;
        rest /= 10;
        if rest == 0 {
            break;
        }
    }
    text.push_str(std::str::from_utf8(&buffer[at..]).unwrap_or_default());
}

/// Whether `value` may lie exactly halfway between two decimals of `count` significant
/// digits (zmij's shortest form has that many): there zmij and `core::fmt` may choose
/// different neighbours (zmij the even one). That needs its exact decimal expansion to
/// have `count + 1` digits: `m·2⁻ᵏ` (m odd) has the digits of `m·5ᵏ` (as `m·5ᵏ / 10ᵏ`),
/// and an integer (`k ≤ 0`) cannot lie halfway.
fn may_be_a_tie(value: f64, count: usize) -> bool {
    let bits = value.to_bits();
    let (exponent_bits, fraction) = ((bits >> 52) & 0x7ff, bits & ((1 << 52) - 1));
    let (mut m, mut e) = match exponent_bits {
        0 => (fraction, -1074),
        _ => (fraction | 1 << 52, exponent_bits as i32 - 1075),
    };
    if m == 0 {
        return false;
    }
    e += m.trailing_zeros() as i32;
    m >>= m.trailing_zeros();
    // 5²⁷ > 10¹⁸: more digits than the 18 a tie of 17 needs.
    if !(-26..0).contains(&e) {
        return false;
    }
    let exact = u128::from(m) * 5u128.pow(e.unsigned_abs());
    exact.checked_ilog10().map_or(0, |d| d as usize + 1) == count + 1
}

/// A numeric table: the column `index_name` with `index`, then one column per
/// `(name, values)`, one row per index value (a column shorter than the index leaves
/// its cells empty).
pub fn table<S: AsRef<str>>(index_name: &str, index: &[f64], columns: &[(S, &[f64])]) -> String {
    let names = std::iter::once(index_name).chain(columns.iter().map(|(n, _)| n.as_ref()));
    let mut writer = Writer::new(names);
    for (k, x) in index.iter().enumerate() {
        writer.number(*x);
        for (_, values) in columns {
            writer.optional(values.get(k).copied());
        }
        writer.end_row();
    }
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(text: &str, comments: bool) -> Vec<(usize, Vec<String>)> {
        let mut reader = Reader::new(text.as_bytes());
        if comments {
            reader = reader.skip_comments();
        }
        let mut out = Vec::new();
        while let Some(row) = reader.next_row().unwrap() {
            out.push((row.line, row.iter().map(String::from).collect()));
        }
        out
    }

    #[test]
    fn reads_the_dialect() {
        let text = "\u{feff}a, b ,c\r\n\n# note\n 1,\"x, \"\"y\"\"\",  \n";
        let cells = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            rows(text, true),
            vec![
                (1, cells(&["a", "b", "c"])),
                (4, cells(&["1", "x, \"y\"", ""]))
            ]
        );
        assert_eq!(rows(text, false)[1], (3, cells(&["# note"])));
        assert_eq!(fields(r#"a,"b,c","d""e""#), ["a", "b,c", "d\"e"]);
        let bad = Reader::new(&b"a\n\xff\n"[..]).next_row().map(|_| ());
        assert!(bad.is_ok());
        let mut reader = Reader::new(&b"a\n\xff\n"[..]);
        reader.next_row().unwrap();
        let error = reader.next_row().unwrap_err();
        assert!(error.to_string().contains("line 2"), "{error}");
    }

    /// Oracle: `next_row` and `str::parse`. Rows read through `next_numbers` (falling
    /// back to `next_row`) give the same lines and the same numbers bit for bit, over
    /// lines of every kind and a buffer so small that lines cross its end.
    #[test]
    fn numbers_read_as_rows_parse() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let cells = [
            "0.30010000000000003",
            "-1.5e-7",
            " 2 ",
            "\t+3.25",
            "1e",
            ".5",
            "5.",
            "nan",
            "-inf",
            "0x10",
            "",
            "\"4\"",
            "1e308",
            "4.9e-324",
            "123456789012345678901234",
        ];
        let mut text = String::from("time_s,a\n");
        for _ in 0..400 {
            let n = rng.random_range(1..4);
            let line: Vec<&str> = (0..n)
                .map(|_| cells[rng.random_range(0..cells.len())])
                .collect();
            text.push_str(&line.join(","));
            text.push_str(["\n", "\r\n", "\n\n", "\n# c\n"][rng.random_range(0..4)]);
        }
        let parse = |cell: &str| cell.parse::<f64>().map_or(u64::MAX, f64::to_bits);
        let mut slow = Reader::new(text.as_bytes()).skip_comments();
        let mut expected = Vec::new();
        while let Some(row) = slow.next_row().unwrap() {
            expected.push((row.line, row.iter().map(parse).collect::<Vec<_>>()));
        }
        let mut fast =
            Reader::new(std::io::BufReader::with_capacity(64, text.as_bytes())).skip_comments();
        let (mut got, mut values, mut fast_rows) = (Vec::new(), Vec::new(), 0);
        loop {
            if let Some(line) = fast.next_numbers(&mut values).unwrap() {
                got.push((line, values.iter().map(|v| v.to_bits()).collect()));
                fast_rows += 1;
                continue;
            }
            let Some(row) = fast.next_row().unwrap() else {
                break;
            };
            got.push((row.line, row.iter().map(parse).collect::<Vec<_>>()));
        }
        assert_eq!(got, expected);
        assert!(fast_rows > 50, "{fast_rows} rows through the fast path");
    }

    /// Oracle: `{:?}` of `core::fmt`. The numbers come out byte for byte as it writes
    /// them: random bit patterns (every exponent, subnormals), the edges of the fixed
    /// notation (10⁻⁴, 10¹⁶ and their neighbours), powers of ten and integers, values
    /// halfway between two shortest candidates, zeros, infinities and NaN.
    #[test]
    fn numbers_are_written_as_debug_writes_them() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let mut values: Vec<f64> = (0..400_000).map(|_| f64::from_bits(rng.random())).collect();
        values.extend((0..200_000).map(|_| rng.random_range(-1e3..1e3)));
        values.extend((0..100_000).map(|_| rng.random_range(-1.0..1.0) * 1e-6));
        for edge in [1e-4, 1e16, 1.0, 0.1, 5e-324, f64::MAX, f64::MIN_POSITIVE] {
            let bits = f64::to_bits(edge);
            values.extend((bits - 3..=bits + 3).map(f64::from_bits));
        }
        values.extend((-330..310).map(|k| 10f64.powi(k)));
        // Halfway cases: quarters near 2⁵¹ (…385.25 between …385.2 and …385.3), and
        // dyadic fractions such as 1 + 2⁻¹⁷ = 1.00000762939453125.
        values.extend((0..4000).map(|k| 2190880748091000.0 + f64::from(k) * 0.25));
        values.extend((1..4000).map(|k| 1.0 + f64::from(k) * 2f64.powi(-17)));
        values.extend((1..4000).map(|k| f64::from(k) * 2f64.powi(-20)));
        values.extend((0..2000).map(|k| f64::from(k) * 7.0 - 1000.0));
        values.extend([0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN]);
        let mut text = String::new();
        for &v in &values {
            for v in [v, -v] {
                text.clear();
                push_number(&mut text, v);
                assert_eq!(text, format!("{v:?}"), "bits {:#x}", v.to_bits());
            }
        }
    }

    /// Oracle: the reader. What the writer writes reads back cell for cell, numbers bit
    /// for bit.
    #[test]
    fn writes_what_reads_back() {
        let values = [0.1, -1e-300, 1.0 / 3.0, 12345678.9, f64::MAX];
        let text = table(
            "frequency_hz",
            &[1.0, 2.0, 4.0],
            &[("a", &values[..2]), ("b", &values[2..])],
        );
        assert_eq!(text.lines().next(), Some("frequency_hz,a,b"));
        let back = rows(&text, false);
        let cell = |row: usize, column: usize| back[row].1[column].parse::<f64>().unwrap();
        assert_eq!((cell(1, 1), cell(2, 1)), (0.1, -1e-300));
        assert_eq!(
            (cell(1, 2), cell(2, 2), cell(3, 2)),
            (1.0 / 3.0, 12345678.9, f64::MAX)
        );
        // The short column `a` leaves its last cell empty.
        assert_eq!(back[3].1[1], "");
        let mut w = Writer::new(["name", "n"]);
        w.text("a, \"b\"").value(3).end_row();
        w.text(" edge").optional(None).end_row();
        let back = rows(&w.finish(), false);
        assert_eq!(back[1].1, ["a, \"b\"", "3"]);
        assert_eq!(back[2].1, [" edge", ""]);
    }
}
