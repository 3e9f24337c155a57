//! The PLY header: the magic line, the format, the elements and their
//! typed properties, parsed strictly; and the lookups of properties by
//! name.

use crate::error::{Error, Location, Result};
use crate::io::text::{as_text, snippet, TextLines};
use std::path::Path;

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    pub(super) fn from_name(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    pub(super) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    pub(super) fn is_int(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The range of an integer type.
    pub(super) fn int_range(self) -> (i64, i64) {
        match self {
            Scalar::I8 => (i8::MIN as i64, i8::MAX as i64),
            Scalar::U8 => (0, u8::MAX as i64),
            Scalar::I16 => (i16::MIN as i64, i16::MAX as i64),
            Scalar::U16 => (0, u16::MAX as i64),
            Scalar::I32 => (i32::MIN as i64, i32::MAX as i64),
            Scalar::U32 => (0, u32::MAX as i64),
            Scalar::F32 | Scalar::F64 => (i64::MIN, i64::MAX),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Kind {
    Scalar(Scalar),
    List(Scalar, Scalar),
}

#[derive(Debug)]
pub(super) struct Property {
    pub(super) name: String,
    pub(super) kind: Kind,
}

#[derive(Debug)]
pub(super) struct Element {
    pub(super) name: String,
    pub(super) count: u64,
    pub(super) props: Vec<Property>,
    pub(super) line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

impl Encoding {
    pub(super) fn name(self) -> &'static str {
        match self {
            Encoding::Ascii => "PLY ascii",
            Encoding::BinaryLe => "PLY binary little-endian",
            Encoding::BinaryBe => "PLY binary big-endian",
        }
    }
}

/// The names of the properties of `e`, for messages.
pub(super) fn names(e: &Element) -> String {
    e.props
        .iter()
        .map(|p| p.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The first of `names` that `e` has as a scalar property.
pub(super) fn scalar(e: &Element, names: &[&str]) -> Option<usize> {
    names.iter().find_map(|n| {
        e.props
            .iter()
            .position(|p| p.name == *n && matches!(p.kind, Kind::Scalar(_)))
    })
}

/// Three scalar properties by name: all of them, or why not (None: none).
pub(super) fn triple(
    e: &Element,
    sets: &[[&str; 3]],
) -> std::result::Result<Option<[usize; 3]>, String> {
    for set in sets {
        let found: Vec<Option<usize>> = set.iter().map(|n| scalar(e, &[n])).collect();
        match (found[0], found[1], found[2]) {
            (Some(a), Some(b), Some(c)) => return Ok(Some([a, b, c])),
            (None, None, None) => continue,
            _ => {
                let have: Vec<&str> = set
                    .iter()
                    .zip(&found)
                    .filter(|(_, f)| f.is_some())
                    .map(|(n, _)| *n)
                    .collect();
                return Err(format!(
                    "only {} of `{}`",
                    have.join(", "),
                    set.join("`, `")
                ));
            }
        }
    }
    Ok(None)
}

/// A parsed header.
pub(super) struct Header {
    pub(super) encoding: Encoding,
    pub(super) elements: Vec<Element>,
    /// Byte offset of the body.
    pub(super) body_start: usize,
    /// Lines in the header.
    pub(super) lines: usize,
    /// Images named by `comment TextureFile <name>`.
    pub(super) textures: Vec<String>,
}

/// Parses the header.
pub(super) fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    check_magic(bytes, path)?;
    let body_start = header_end(bytes, path)?;
    let header = as_text(&bytes[..body_start], path, "PLY header")?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut textures = Vec::new();
    let mut n_lines = 0;
    for (n, l) in TextLines::new(header) {
        n_lines = n;
        let t: Vec<&str> = l.split_whitespace().collect();
        let bad = |expected: &str, hint: &str| {
            Error::format(
                path,
                Location::Line(n),
                expected,
                format!("`{}`", snippet(l)),
                hint,
            )
        };
        match t.first().copied() {
            _ if n == 1 => {}
            Some("comment")
                if t.get(1)
                    .is_some_and(|w| w.eq_ignore_ascii_case("texturefile")) =>
            {
                let name = l.trim_start()[7..].trim_start()[11..].trim();
                if !name.is_empty() {
                    textures.push(name.to_string());
                }
            }
            Some("comment") | Some("obj_info") | None => {}
            Some("end_header") => break,
            Some("format") => {
                if encoding.is_some() {
                    return Err(bad("one `format` line", "remove the second one"));
                }
                encoding = Some(format_line(&t, &bad)?);
            }
            Some("element") => elements.push(element_line(&t, n, &bad)?),
            Some("property") => {
                let Some(e) = elements.last_mut() else {
                    return Err(bad(
                        "an `element` line before the first `property`",
                        "properties belong to the element declared before them",
                    ));
                };
                let p = property_line(&t, &bad)?;
                if e.props.iter().any(|q| q.name == p.name) {
                    return Err(bad(
                        "a property name not already used in this element",
                        "property names must be unique",
                    ));
                }
                e.props.push(p);
            }
            Some(_) => {
                return Err(bad(
                    "a header line (format, element, property, comment, obj_info or end_header)",
                    "the header is corrupt",
                ))
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err(Error::format(
            path,
            Location::Line(2),
            "a `format` line",
            "none in the header",
            "add `format ascii 1.0` or `format binary_little_endian 1.0` after `ply`",
        ));
    };
    Ok(Header {
        encoding,
        elements,
        body_start,
        lines: n_lines,
        textures,
    })
}

/// An error at the current header line: what was expected, and a hint.
type Bad<'a> = dyn Fn(&str, &str) -> Error + 'a;

/// Refuses a file whose first line is not `ply`.
fn check_magic(bytes: &[u8], path: &Path) -> Result<()> {
    let first = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
    if first.trim_ascii() == b"ply" {
        return Ok(());
    }
    let head: String = String::from_utf8_lossy(&bytes[..bytes.len().min(16)])
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    Err(Error::format(
        path,
        Location::Line(1),
        "`ply` on the first line",
        if bytes.is_empty() {
            "an empty file".to_string()
        } else {
            format!("`{}`", head.trim())
        },
        "this is not a PLY file",
    ))
}

/// The byte offset after the `end_header` line.
fn header_end(bytes: &[u8], path: &Path) -> Result<usize> {
    let mut pos = 0;
    while pos < bytes.len() {
        let nl = bytes[pos..].iter().position(|&b| b == b'\n');
        let stop = nl.map_or(bytes.len(), |i| pos + i);
        let line = &bytes[pos..stop];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.trim_ascii_end() == b"end_header" {
            return Ok(nl.map_or(bytes.len(), |_| stop + 1));
        }
        pos = stop + 1;
    }
    Err(Error::format(
        path,
        Location::File,
        "an `end_header` line",
        "end of file",
        "the header is incomplete or the file is truncated",
    ))
}

/// The encoding of a `format` line split into words `t`.
fn format_line(t: &[&str], bad: &Bad) -> Result<Encoding> {
    const FORMATS: &str =
        "`format ascii 1.0`, `format binary_little_endian 1.0` or `format binary_big_endian 1.0`";
    if t.len() != 3 || !(t[2] == "1.0" || t[2] == "1") {
        return Err(bad(FORMATS, "only PLY version 1.0 exists"));
    }
    Ok(match t[1] {
        "ascii" => Encoding::Ascii,
        "binary_little_endian" => Encoding::BinaryLe,
        "binary_big_endian" => Encoding::BinaryBe,
        _ => return Err(bad(FORMATS, "unknown PLY format")),
    })
}

/// The element declared by an `element` line (line `n`) split into words `t`.
fn element_line(t: &[&str], n: usize, bad: &Bad) -> Result<Element> {
    let count = match t {
        [_, _, c] if crate::io::text::is_uint_literal(c) => c.parse::<u64>().ok(),
        _ => None,
    };
    let Some(count) = count else {
        return Err(bad(
            "`element <name> <count>`",
            "the count must be a non-negative integer",
        ));
    };
    Ok(Element {
        name: t[1].to_string(),
        count,
        props: Vec::new(),
        line: n,
    })
}

/// The property declared by a `property` line split into words `t`.
fn property_line(t: &[&str], bad: &Bad) -> Result<Property> {
    const DECLARATION: &str = "`property <type> <name>` or `property list <type> <type> <name>`";
    let ty = |s: &str| {
        Scalar::from_name(s).ok_or_else(|| {
            bad(
                DECLARATION,
                "types are char, uchar, short, ushort, int, uint, float, double (or int8 ... float64)",
            )
        })
    };
    let (kind, name) = match t {
        [_, "list", c, i, name] => {
            let c = ty(c)?;
            if !c.is_int() {
                return Err(bad(
                    "an integer type for the list length",
                    "list lengths are integers, e.g. `uchar`",
                ));
            }
            (Kind::List(c, ty(i)?), name)
        }
        [_, s, name] if *s != "list" => (Kind::Scalar(ty(s)?), name),
        _ => return Err(bad(DECLARATION, "fix the property declaration")),
    };
    Ok(Property {
        name: name.to_string(),
        kind,
    })
}
