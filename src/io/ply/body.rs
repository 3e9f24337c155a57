//! The PLY body, ASCII lines or binary values ([`Body`]), read one typed
//! value at a time with its line or byte offset, and the face and strip
//! index lists.

use super::header::{Element, Scalar};
use crate::error::{Error, Location, Result};
use crate::io::text::{next_nonblank, snippet, TextLines};
use std::path::Path;

/// A value read from the body.
#[derive(Debug, Clone, Copy)]
pub(super) enum Num {
    I(i64),
    F(f64),
}

impl Num {
    pub(super) fn as_f64(self) -> f64 {
        match self {
            Num::I(i) => i as f64,
            Num::F(f) => f,
        }
    }
}

/// Reads the `n` indices of one face into `poly` (a face of fewer than 3
/// is read whole and left for the caller to drop).
#[allow(clippy::too_many_arguments)]
pub(super) fn read_face(
    body: &mut Body<'_>,
    path: &Path,
    it: Scalar,
    n: u64,
    nv: usize,
    ctx: Ctx<'_>,
    poly: &mut Vec<u32>,
) -> Result<()> {
    body.ensure(path, it, n, ctx)?;
    poly.clear();
    for _ in 0..n {
        poly.push(read_index(body, path, it, nv, ctx)?);
    }
    Ok(())
}

/// One vertex index, checked against the `nv` vertices.
pub(super) fn read_index(
    body: &mut Body<'_>,
    path: &Path,
    it: Scalar,
    nv: usize,
    ctx: Ctx<'_>,
) -> Result<u32> {
    let at = body.loc();
    let v = body.read(path, it, ctx)?;
    match v {
        Num::I(x) if x >= 0 && (x as u64) < nv as u64 => Ok(x as u32),
        _ => Err(Error::format(
            path,
            at,
            format!(
                "vertex indices from 0 to {} in {}",
                nv as i64 - 1,
                ctx.what()
            ),
            format!("index {}", v.as_f64()),
            "the face refers to a vertex that does not exist",
        )),
    }
}

/// Reads one triangle strip of `n` indices (-1 restarts the strip) and
/// appends its triangles, every second one reversed so that all keep the
/// strip's orientation.
#[allow(clippy::too_many_arguments)]
pub(super) fn read_strip(
    body: &mut Body<'_>,
    path: &Path,
    it: Scalar,
    n: u64,
    nv: usize,
    ctx: Ctx<'_>,
    strip: &mut Vec<u32>,
    triangles: &mut Vec<[u32; 3]>,
) -> Result<()> {
    body.ensure(path, it, n, ctx)?;
    strip.clear();
    let flush = |strip: &mut Vec<u32>, triangles: &mut Vec<[u32; 3]>| {
        for j in 2..strip.len() {
            let (a, b, c) = (strip[j - 2], strip[j - 1], strip[j]);
            triangles.push(if j % 2 == 0 { [a, b, c] } else { [b, a, c] });
        }
        strip.clear();
    };
    for _ in 0..n {
        let at = body.loc();
        match body.read(path, it, ctx)? {
            Num::I(-1) => flush(strip, triangles),
            Num::I(x) if x >= 0 && (x as u64) < nv as u64 => strip.push(x as u32),
            v => {
                return Err(Error::format(
                    path,
                    at,
                    format!(
                        "vertex indices from 0 to {} (or -1 between strips) in {}",
                        nv as i64 - 1,
                        ctx.what()
                    ),
                    format!("index {}", v.as_f64()),
                    "the strip refers to a vertex that does not exist",
                ))
            }
        }
    }
    flush(strip, triangles);
    Ok(())
}

/// A colour channel in [0, 1], or the range the value should have been in.
pub(super) fn color(v: Num, t: Scalar) -> std::result::Result<f32, &'static str> {
    match v {
        Num::I(i) if (0..=255).contains(&i) => Ok(i as f32 / 255.0),
        Num::I(_) => Err("an integer from 0 to 255"),
        Num::F(f) if (0.0..=1.0).contains(&f) => Ok(f as f32),
        Num::F(_) if t.is_int() => Err("an integer from 0 to 255"),
        Num::F(_) => Err("a number from 0 to 1"),
    }
}

/// What is being read, for error messages.
#[derive(Clone, Copy)]
pub(super) struct Ctx<'a> {
    pub(super) elem: &'a str,
    pub(super) i: u64,
    pub(super) prop: &'a str,
}

impl Ctx<'_> {
    pub(super) fn what(&self) -> String {
        format!("property `{}` of {} {}", self.prop, self.elem, self.i)
    }
}

/// The body of a PLY file being read.
pub(super) enum Body<'a> {
    Ascii {
        lines: TextLines<'a>,
        toks: Vec<&'a str>,
        next: usize,
        line: usize,
    },
    Binary {
        data: &'a [u8],
        pos: usize,
        /// Big-endian values.
        big: bool,
    },
}

impl<'a> Body<'a> {
    /// Where the next value is.
    pub(super) fn loc(&self) -> Location {
        match self {
            Body::Ascii { line, .. } => Location::Line(*line),
            Body::Binary { pos, .. } => Location::Byte(*pos as u64),
        }
    }

    /// Starts instance `i` of element `e` (ASCII: reads its line).
    pub(super) fn start(&mut self, path: &Path, e: &Element, i: u64) -> Result<()> {
        if let Body::Ascii {
            lines,
            toks,
            next,
            line,
        } = self
        {
            if e.props.is_empty() {
                toks.clear();
                *next = 0;
                return Ok(());
            }
            match next_nonblank(lines) {
                Some((n, l)) => {
                    *line = n;
                    toks.clear();
                    toks.extend(l.split_whitespace());
                    *next = 0;
                }
                None => {
                    return Err(Error::format(
                        path,
                        Location::Line(lines.line_no() + 1),
                        format!("{} {} of {} (a line of values)", e.name, i, e.count),
                        "end of file",
                        format!(
                            "the header (line {}) announces {} {} elements; the file is truncated or the count is wrong",
                            e.line, e.count, e.name
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Reads one value of type `t`.
    pub(super) fn read(&mut self, path: &Path, t: Scalar, ctx: Ctx<'_>) -> Result<Num> {
        match self {
            Body::Ascii {
                toks, next, line, ..
            } => {
                let Some(tok) = toks.get(*next).copied() else {
                    return Err(Error::format(
                        path,
                        Location::Line(*line),
                        ctx.what(),
                        format!("the end of the line after {} values", toks.len()),
                        "each element is one line holding exactly its values",
                    ));
                };
                *next += 1;
                let bad = |expected: String| {
                    Error::format(
                        path,
                        Location::Line(*line),
                        expected,
                        format!("`{}`", snippet(tok)),
                        "the file is corrupt or does not match its header",
                    )
                };
                if t.is_int() {
                    let (lo, hi) = t.int_range();
                    match tok.parse::<i64>() {
                        Ok(v) if (lo..=hi).contains(&v) => Ok(Num::I(v)),
                        _ => Err(bad(format!(
                            "{} as an integer from {lo} to {hi}",
                            ctx.what()
                        ))),
                    }
                } else {
                    tok.parse::<f64>()
                        .map(Num::F)
                        .map_err(|_| bad(format!("{} as a number", ctx.what())))
                }
            }
            Body::Binary { data, pos, big } => {
                let size = t.size();
                let left = data.len() - *pos;
                if left < size {
                    return Err(Error::format(
                        path,
                        Location::Byte(*pos as u64),
                        format!("{size} bytes for {}", ctx.what()),
                        format!("{left} bytes before the end of the file"),
                        "the file is truncated",
                    ));
                }
                let mut b = [0u8; 8];
                b[..size].copy_from_slice(&data[*pos..*pos + size]);
                if *big {
                    b[..size].reverse();
                }
                *pos += size;
                Ok(match t {
                    Scalar::I8 => Num::I(b[0] as i8 as i64),
                    Scalar::U8 => Num::I(b[0] as i64),
                    Scalar::I16 => Num::I(i16::from_le_bytes([b[0], b[1]]) as i64),
                    Scalar::U16 => Num::I(u16::from_le_bytes([b[0], b[1]]) as i64),
                    Scalar::I32 => Num::I(i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i64),
                    Scalar::U32 => Num::I(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i64),
                    Scalar::F32 => Num::F(f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64),
                    Scalar::F64 => Num::F(f64::from_le_bytes(b)),
                })
            }
        }
    }

    /// Fails unless `n` values of type `t` remain (before reading a list).
    pub(super) fn ensure(&self, path: &Path, t: Scalar, n: u64, ctx: Ctx<'_>) -> Result<()> {
        let (have, at, unit) = match self {
            Body::Ascii {
                toks, next, line, ..
            } => ((toks.len() - *next) as u64, Location::Line(*line), "values"),
            Body::Binary { data, pos, .. } => (
                ((data.len() - *pos) / t.size()) as u64,
                Location::Byte(*pos as u64),
                "values before the end of the file",
            ),
        };
        if have < n {
            return Err(Error::format(
                path,
                at,
                format!("{n} list items for {}", ctx.what()),
                format!("only {have} {unit}"),
                "the file is truncated or does not match its header",
            ));
        }
        Ok(())
    }

    /// Skips the `n` items of a list.
    pub(super) fn skip(&mut self, path: &Path, t: Scalar, n: u64, ctx: Ctx<'_>) -> Result<()> {
        self.ensure(path, t, n, ctx)?;
        match self {
            Body::Ascii { .. } => {
                for _ in 0..n {
                    self.read(path, t, ctx)?;
                }
            }
            Body::Binary { pos, .. } => *pos += n as usize * t.size(),
        }
        Ok(())
    }

    /// ASCII: how many values of the current line are not read yet (0 for
    /// a binary body).
    pub(super) fn values_left(&self) -> usize {
        match self {
            Body::Ascii { toks, next, .. } => toks.len() - *next,
            Body::Binary { .. } => 0,
        }
    }

    /// ASCII: drops what is left of the current line and returns its line
    /// number and how many values it had; None for a binary body.
    pub(super) fn discard_line(&mut self) -> Option<(usize, usize)> {
        match self {
            Body::Ascii {
                toks, next, line, ..
            } => {
                *next = toks.len();
                Some((*line, toks.len()))
            }
            Body::Binary { .. } => None,
        }
    }

    /// Ends instance `i` of `e` (ASCII: no values may be left on the line).
    pub(super) fn finish(&mut self, path: &Path, e: &Element, i: u64) -> Result<()> {
        if let Body::Ascii {
            toks, next, line, ..
        } = self
        {
            if *next < toks.len() {
                return Err(Error::format(
                    path,
                    Location::Line(*line),
                    format!("{next} values for {} {i}", e.name),
                    format!("{} values: `{}`", toks.len(), snippet(&toks.join(" "))),
                    format!("the header (line {}) declares the element's properties; the line does not match them", e.line),
                ));
            }
        }
        Ok(())
    }

    /// Fails if anything follows the last element.
    pub(super) fn end(&mut self, path: &Path) -> Result<()> {
        match self {
            Body::Ascii { lines, .. } => {
                if let Some((n, l)) = next_nonblank(lines) {
                    return Err(Error::format(
                        path,
                        Location::Line(n),
                        "end of file after the last element",
                        format!("`{}`", snippet(l)),
                        "the element counts in the header are wrong, or remove the trailing lines",
                    ));
                }
            }
            Body::Binary { data, pos, .. } => {
                if *pos < data.len() {
                    return Err(Error::format(
                        path,
                        Location::Byte(*pos as u64),
                        "end of file after the last element",
                        format!("{} more bytes", data.len() - *pos),
                        "the element counts or property types in the header are wrong",
                    ));
                }
            }
        }
        Ok(())
    }
}
