//! Strict-text helpers shared by the text readers (BJUT, OFF, OBJ, ASCII
//! PLY, ASCII STL): reading a file, UTF-8 with the byte of the first bad
//! sequence, numbered lines, tokens and numbers with their line, the read
//! limits, and snippets of offending text for messages.

use crate::error::{Error, Location, Result};
use std::path::Path;

/// Reads a whole file.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// `bytes` as text: fails at the byte offset of the first NUL byte or of the
/// first invalid UTF-8 sequence. `what` names the expected format.
pub(crate) fn as_text<'a>(bytes: &'a [u8], path: &Path, what: &str) -> Result<&'a str> {
    let hint = format!("the file looks binary or corrupt; check that it really is a {what}");
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        Error::format(
            path,
            Location::Byte(at as u64),
            format!("{what} (UTF-8 text)"),
            format!("the byte 0x{:02x}, which is not valid UTF-8", bytes[at]),
            hint.clone(),
        )
    })?;
    if let Some(at) = bytes.iter().position(|&b| b == 0) {
        return Err(Error::format(
            path,
            Location::Byte(at as u64),
            format!("{what} (text)"),
            "a NUL byte",
            hint,
        ));
    }
    Ok(text)
}

/// Lines of a text with 1-based numbers; a trailing `\r` is removed.
#[derive(Clone)]
pub(crate) struct TextLines<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl<'a> TextLines<'a> {
    /// Lines of `text`, the first numbered 1.
    pub(crate) fn new(text: &'a str) -> Self {
        TextLines {
            text,
            pos: 0,
            line: 0,
        }
    }

    /// Lines of `text` starting at byte `pos`, which is on line `line_no + 1`.
    pub(crate) fn starting_at(text: &'a str, pos: usize, line_no: usize) -> Self {
        TextLines {
            text,
            pos: pos.min(text.len()),
            line: line_no,
        }
    }

    /// The number of the line last returned (0 before the first).
    pub(crate) fn line_no(&self) -> usize {
        self.line
    }

    /// Bytes not yet returned.
    pub(crate) fn bytes_left(&self) -> u64 {
        (self.text.len() - self.pos) as u64
    }
}

impl<'a> Iterator for TextLines<'a> {
    type Item = (usize, &'a str);
    fn next(&mut self) -> Option<(usize, &'a str)> {
        if self.pos >= self.text.len() {
            return None;
        }
        let rest = &self.text[self.pos..];
        let (l, adv) = match rest.find('\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        self.pos += adv;
        self.line += 1;
        Some((self.line, l.strip_suffix('\r').unwrap_or(l)))
    }
}

/// The next line that is not blank.
pub(crate) fn next_nonblank<'a>(lines: &mut TextLines<'a>) -> Option<(usize, &'a str)> {
    lines.find(|(_, l)| !l.trim().is_empty())
}

/// Exactly `N` whitespace-separated tokens of `line`, or an error saying
/// `expected` was wanted.
pub(crate) fn tokens<'a, const N: usize>(
    line: &'a str,
    path: &Path,
    n: usize,
    expected: &str,
) -> Result<[&'a str; N]> {
    let mut out = [""; N];
    let mut it = line.split_whitespace();
    let mut k = 0;
    for t in it.by_ref() {
        if k == N {
            k += 1;
            break;
        }
        out[k] = t;
        k += 1;
    }
    let total = k + it.count();
    if total != N {
        return Err(Error::format(
            path,
            Location::Line(n),
            expected,
            format!("{total} fields: `{}`", snippet(line)),
            "each line of this section has a fixed number of fields",
        ));
    }
    Ok(out)
}

/// A finite f64 token (`what` names it in the error).
pub(crate) fn parse_f64(tok: &str, path: &Path, n: usize, what: &str) -> Result<f64> {
    match tok.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(Error::format(
            path,
            Location::Line(n),
            format!("{what} as a finite number"),
            format!("`{}` (not finite)", snippet(tok)),
            "NaN and infinite values are not allowed; fix or remove the vertex",
        )),
        Err(_) => Err(Error::format(
            path,
            Location::Line(n),
            format!("{what} as a number"),
            format!("`{}`", snippet(tok)),
            "the file is corrupt or not in the format its name suggests",
        )),
    }
}

/// A non-negative integer token (digits only).
pub(crate) fn parse_u64(tok: &str, path: &Path, n: usize, what: &str) -> Result<u64> {
    tok.parse::<u64>()
        .ok()
        .filter(|_| is_uint_literal(tok))
        .ok_or_else(|| {
            Error::format(
                path,
                Location::Line(n),
                format!("{what} as a non-negative integer"),
                format!("`{}`", snippet(tok)),
                "the file is corrupt or not in the format its name suggests",
            )
        })
}

/// True for a token that is a finite number.
pub(crate) fn is_finite_number(tok: &str) -> bool {
    tok.parse::<f64>().is_ok_and(f64::is_finite)
}

/// True for a token of ASCII digits only.
pub(crate) fn is_uint_literal(tok: &str) -> bool {
    !tok.is_empty() && tok.bytes().all(|b| b.is_ascii_digit())
}

/// Checks a count announced on line `n` against `limit` and against the
/// bytes left in the file (`count * min_bytes` must fit in `bytes_left + 1`,
/// the `+ 1` allowing a last line without a newline). Returns it as usize.
#[allow(clippy::too_many_arguments)]
pub(crate) fn check_count(
    path: &Path,
    n: usize,
    what: &str,
    count: u64,
    limit: usize,
    limit_name: &str,
    min_bytes: u64,
    bytes_left: u64,
) -> Result<usize> {
    check_limit(path, Location::Line(n), what, count, limit, limit_name)?;
    let need = count.saturating_mul(min_bytes);
    if need > bytes_left.saturating_add(1) {
        return Err(Error::format(
            path,
            Location::Line(n),
            format!("room for {count} {what} of at least {min_bytes} bytes each ({need} bytes)"),
            format!("only {bytes_left} bytes after this line"),
            "the count is wrong or the file is truncated",
        ));
    }
    Ok(count as usize)
}

/// Checks a count against a reader limit.
pub(crate) fn check_limit(
    path: &Path,
    at: Location,
    what: &str,
    count: u64,
    limit: usize,
    limit_name: &str,
) -> Result<usize> {
    match usize::try_from(count) {
        Ok(c) if c <= limit => Ok(c),
        _ => Err(Error::format(
            path,
            at,
            format!("at most {limit} {what} (the `{limit_name}` read limit)"),
            format!("{count} {what}"),
            format!("raise `{limit_name}` if the file really is this large, or check the count"),
        )),
    }
}

/// A short, single-line excerpt of `s` for error messages.
pub(crate) fn snippet(s: &str) -> String {
    const MAX: usize = 60;
    let s = s.trim();
    if s.chars().count() <= MAX {
        s.to_string()
    } else {
        let cut: String = s.chars().take(MAX).collect();
        format!("{cut}…")
    }
}

/// A colour component in [0, 1] as a 0-255 integer.
pub(crate) fn to_u8(c: f32) -> u8 {
    if c.is_nan() {
        0
    } else {
        (c.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// The position `p` of line `n` in homogeneous coordinates with weight
/// `w` (its token): divided by it; a zero weight is refused (`hint` says
/// how to mend the line).
pub(crate) fn divide_by_weight(
    p: [f64; 3],
    w: &str,
    path: &Path,
    n: usize,
    hint: &str,
) -> Result<[f64; 3]> {
    let w = parse_f64(w, path, n, "the weight w")?;
    if w == 0.0 {
        return Err(Error::format(
            path,
            Location::Line(n),
            "a non-zero weight w",
            "`0`",
            hint,
        ));
    }
    Ok(if w == 1.0 {
        p
    } else {
        [p[0] / w, p[1] / w, p[2] / w]
    })
}
