//! Splitting CSV lines into fields and parsing typed values with a precise location for errors.
//!
//! highD files are plain comma-separated values without quoting; a line ends in `\n` (an optional `\r`
//! before it is removed). No line may be longer than [`MAX_LINE`] bytes (a highD row is about 200), so buffers
//! stay bounded whatever the input; field offsets are `usize` and cannot wrap. Raw input echoed in an error
//! message goes through [`echo`]: control characters escaped, cut to a few dozen characters.

use std::path::Path;

use crate::error::{HighdError, Result};

/// The longest line accepted in any highD file (1 MiB, far above any real row: tracks rows are about 200 bytes,
/// a recordingMeta row with its lane markings well under 1 KiB).
pub const MAX_LINE: usize = 1 << 20;

/// Characters of raw input echoed in an error message before it is cut.
pub const ECHO_CHARS: usize = 80;

/// Splits `line` (without its newline) into field ranges `start..end`, reusing `out`.
pub fn split_fields(line: &[u8], out: &mut Vec<(usize, usize)>) {
    // A plain loop beats memchr here: fields are a few bytes long, so its per-call setup dominates.
    out.clear();
    let mut start = 0usize;
    for (pos, &b) in line.iter().enumerate() {
        if b == b',' {
            out.push((start, pos));
            start = pos + 1;
        }
    }
    out.push((start, line.len()));
}

/// Raw input made fit for an error message: invalid UTF-8 replaced, control and other non-printing characters
/// escaped (`\u{1}`, `\n`), cut after `max` characters with a note of the full length in bytes.
pub fn echo(bytes: &[u8], max: usize) -> String {
    let text = String::from_utf8_lossy(bytes);
    let mut out = String::new();
    for (n, c) in text.chars().enumerate() {
        if n == max {
            out.push_str(&format!("… ({} bytes in all)", bytes.len()));
            break;
        }
        if c.is_control() || c == '"' || c == '\\' {
            out.extend(c.escape_debug());
        } else {
            out.push(c);
        }
    }
    out
}

/// The error for a line longer than [`MAX_LINE`].
pub fn line_too_long(file: &Path, line: u64) -> HighdError {
    HighdError::At {
        file: file.to_path_buf(),
        line,
        column: None,
        message: format!(
            "line longer than {MAX_LINE} bytes, the longest accepted (a highD row is a few hundred bytes)"
        ),
    }
}

/// Removes a trailing `\r`.
pub fn trim_cr(line: &[u8]) -> &[u8] {
    match line.last() {
        Some(b'\r') => &line[..line.len() - 1],
        _ => line,
    }
}

/// Where a field sits, for error messages.
#[derive(Clone, Copy)]
pub struct FieldAt<'a> {
    /// The file.
    pub file: &'a Path,
    /// 1-based line.
    pub line: u64,
    /// 0-based column index in the file.
    pub column: usize,
    /// Column name.
    pub name: &'static str,
}

impl FieldAt<'_> {
    /// A parse error at this field.
    pub fn error(&self, expected: &'static str, found: &[u8]) -> HighdError {
        HighdError::Parse {
            file: self.file.to_path_buf(),
            line: self.line,
            column: self.column + 1,
            name: self.name,
            expected,
            found: echo(found, ECHO_CHARS),
        }
    }
}

/// Parses a decimal integer (optional sign, digits only).
pub fn parse_int(bytes: &[u8], at: FieldAt<'_>) -> Result<i64> {
    let (neg, digits) = match bytes.first() {
        Some(b'-') => (true, &bytes[1..]),
        Some(b'+') => (false, &bytes[1..]),
        _ => (false, bytes),
    };
    if digits.is_empty() || digits.len() > 18 {
        return Err(at.error("an integer", bytes));
    }
    let mut v: i64 = 0;
    for &b in digits {
        if !b.is_ascii_digit() {
            return Err(at.error("an integer", bytes));
        }
        v = v * 10 + i64::from(b - b'0');
    }
    Ok(if neg { -v } else { v })
}

/// Parses an integer that must fit in i32.
pub fn parse_i32(bytes: &[u8], at: FieldAt<'_>) -> Result<i32> {
    let v = parse_int(bytes, at)?;
    i32::try_from(v).map_err(|_| at.error("an integer within 32 bits", bytes))
}

/// Exact powers of ten representable in f64.
pub(crate) const POW10: [f64; 16] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15];

/// Fast path for plain decimals such as `-123.45` with at most 15 digits: the integer mantissa and the power of
/// ten are exact in f64, so one IEEE division gives the correctly rounded value, identical to `str::parse`.
#[inline]
fn parse_simple_decimal(bytes: &[u8]) -> Option<f64> {
    let (neg, rest) = match bytes.first()? {
        b'-' => (true, &bytes[1..]),
        b'+' => (false, &bytes[1..]),
        _ => (false, bytes),
    };
    let mut mantissa: u64 = 0;
    let mut digits = 0u32;
    let mut frac_digits = 0u32;
    let mut seen_dot = false;
    for &b in rest {
        match b {
            b'0'..=b'9' => {
                // Past 15 digits the slow path takes over (and the u64 mantissa would overflow past 19).
                if digits == 15 {
                    return None;
                }
                mantissa = mantissa * 10 + u64::from(b - b'0');
                digits += 1;
                frac_digits += u32::from(seen_dot);
            }
            b'.' if !seen_dot => seen_dot = true,
            _ => return None,
        }
    }
    if digits == 0 || digits > 15 {
        return None;
    }
    let v = mantissa as f64 / POW10[frac_digits as usize];
    Some(if neg { -v } else { v })
}

/// Parses a finite float (decimal or exponent notation).
#[inline]
pub fn parse_f64(bytes: &[u8], at: FieldAt<'_>) -> Result<f64> {
    if let Some(v) = parse_simple_decimal(bytes) {
        return Ok(v);
    }
    let s = std::str::from_utf8(bytes).map_err(|_| at.error("a finite number", bytes))?;
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(at.error("a finite number", bytes)),
    }
}

/// Parses a `;`-separated list of finite floats (lane markings).
pub fn parse_f64_list(bytes: &[u8], at: FieldAt<'_>) -> Result<Vec<f64>> {
    bytes
        .split(|&b| b == b';')
        .map(|p| parse_f64(p, at).map_err(|_| at.error("';'-separated finite numbers", bytes)))
        .collect()
}

/// Parses a UTF-8 string field.
pub fn parse_str(bytes: &[u8], at: FieldAt<'_>) -> Result<String> {
    std::str::from_utf8(bytes).map(str::to_string).map_err(|_| at.error("UTF-8 text", bytes))
}

/// Maps required column names to their index in a header line; extra columns are ignored.
pub fn header_index<const N: usize>(
    file: &Path,
    header: &[u8],
    names: &[&'static str; N],
) -> Result<([usize; N], usize)> {
    let header = trim_cr(header);
    let header = header.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(header);
    if let Some(pos) = header.iter().position(|&b| b == 0) {
        return Err(HighdError::At {
            file: file.to_path_buf(),
            line: 1,
            column: None,
            message: format!(
                "expected the highD CSV header, found binary data (a NUL byte at offset {pos}): {}",
                echo(&header[..pos.min(ECHO_CHARS)], ECHO_CHARS / 2)
            ),
        });
    }
    let fields: Vec<&[u8]> = header.split(|&b| b == b',').collect();
    let mut idx = [0usize; N];
    for (slot, name) in idx.iter_mut().zip(names.iter()) {
        *slot =
            fields.iter().position(|f| *f == name.as_bytes()).ok_or_else(|| HighdError::MissingColumn {
                file: file.to_path_buf(),
                column: name,
                found: echo(header, 2 * ECHO_CHARS),
            })?;
    }
    Ok((idx, fields.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at() -> FieldAt<'static> {
        FieldAt { file: Path::new("f.csv"), line: 7, column: 2, name: "x" }
    }

    #[test]
    fn numbers_parse_strictly() {
        assert_eq!(parse_int(b"-42", at()).unwrap(), -42);
        assert!(parse_int(b"4.0", at()).is_err());
        assert!(parse_int(b"", at()).is_err());
        assert_eq!(parse_f64(b"1.0255e+03", at()).unwrap(), 1025.5);
        assert!(parse_f64(b"nan", at()).is_err());
        assert!(parse_f64(b"inf", at()).is_err());
        assert_eq!(parse_f64_list(b"8.51;12.59;16.46", at()).unwrap(), vec![8.51, 12.59, 16.46]);
        let e = parse_f64(b"abc", at()).unwrap_err().to_string();
        assert_eq!(e, "f.csv:7:3: column x: expected a finite number, found \"abc\"");
    }

    proptest::proptest! {
        #[test]
        fn fast_decimal_path_equals_std_parse(m in -999_999_999_999_999i64..999_999_999_999_999, k in 0usize..15) {
            let text = format!("{}", m as f64 / 10f64.powi(k as i32));
            let fixed = format!("{:.*}", k, m as f64 / 10f64.powi(k as i32));
            for t in [text, fixed] {
                let want: f64 = t.parse().unwrap();
                proptest::prop_assert_eq!(parse_f64(t.as_bytes(), at()).unwrap().to_bits(), want.to_bits(), "{}", t);
            }
        }
    }

    #[test]
    fn fast_path_edge_cases() {
        for t in
            ["0", "-0.0", ".5", "5.", "123456789012345", "1234567890123456", "0.000000000000001", "-12.34"]
        {
            let want: f64 = t.parse().unwrap();
            assert_eq!(parse_f64(t.as_bytes(), at()).unwrap().to_bits(), want.to_bits(), "{t}");
        }
        let long = "1".repeat(300);
        assert_eq!(parse_f64(long.as_bytes(), at()).unwrap(), long.parse::<f64>().unwrap());
        assert!(parse_f64(format!("1{}", "0".repeat(400)).as_bytes(), at()).is_err(), "1e400 is not finite");
        assert!(parse_f64(b"-", at()).is_err());
        assert!(parse_f64(b".", at()).is_err());
        assert!(parse_f64(b"1.2.3", at()).is_err());
    }

    #[test]
    fn echo_escapes_control_characters_and_cuts() {
        assert_eq!(echo(b"a\x00b\x1b[31m\n\"", 80), "a\\0b\\u{1b}[31m\\n\\\"");
        let long = echo(&[b'x'; 500], 10);
        assert_eq!(long, "xxxxxxxxxx… (500 bytes in all)");
        assert_eq!(echo(b"\xff\xfeok", 80), "\u{fffd}\u{fffd}ok");
    }

    proptest::proptest! {
        /// Fuzzing the field splitter and the number parsers on arbitrary bytes: the ranges tile the line
        /// around its commas, and the parsers never panic and agree with the standard library.
        #[test]
        fn split_and_parse_arbitrary_bytes(line in proptest::collection::vec(
            proptest::prop_oneof![proptest::num::u8::ANY, proptest::sample::select(b",.-+e0123456789".to_vec())],
            0..200,
        )) {
            let mut out = Vec::new();
            split_fields(&line, &mut out);
            proptest::prop_assert_eq!(out.len(), line.iter().filter(|&&b| b == b',').count() + 1);
            let mut pos = 0;
            for &(a, b) in &out {
                proptest::prop_assert_eq!(a, pos);
                proptest::prop_assert!(b >= a && b <= line.len());
                proptest::prop_assert!(!line[a..b].contains(&b','));
                pos = b + 1;
            }
            proptest::prop_assert_eq!(pos, line.len() + 1);
            for &(a, b) in &out {
                let f = &line[a..b];
                let text = std::str::from_utf8(f).ok();
                match parse_int(f, at()) {
                    Ok(v) => proptest::prop_assert_eq!(Some(v), text.and_then(|t| t.parse::<i64>().ok())),
                    Err(e) => proptest::prop_assert!(!e.to_string().chars().any(char::is_control)),
                }
                if let Ok(v) = parse_f64(f, at()) {
                    let want = text.and_then(|t| t.parse::<f64>().ok());
                    proptest::prop_assert_eq!(Some(v.to_bits()), want.map(f64::to_bits), "{:?}", text);
                }
            }
        }
    }

    #[test]
    fn split_handles_empty_fields() {
        let mut out = Vec::new();
        split_fields(b"a,,b", &mut out);
        assert_eq!(out, vec![(0, 1), (2, 2), (3, 4)]);
    }
}
