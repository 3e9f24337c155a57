//! The BJUT-3D text export (FDViewer), as defined in `schemas/bjut-text.md`.
//!
//! The BJUT-3D face database's viewer exports a scan as text: free header
//! lines about the scanning institute, then a `Vertices N` section, an
//! optional `Texture N` section (one colour per vertex) and a `Faces N`
//! section. [`read`] parses that grammar strictly: every malformed line gives
//! an [`Error::Format`] naming the file, the 1-based line, what was expected,
//! what was found and what to do. Two defects confined to what the mesh
//! can do without are dropped with a warning instead
//! ([`parse_with_report`]): a colour value that is not a number in range
//! drops the Texture section, and a face line with fewer than 3 indices
//! drops that face (unless it is the file's last line, cut short without
//! a newline: a truncated file is refused). Counts are checked against the
//! [`ReadOptions`] limits and against the file size before anything is
//! allocated. [`to_bytes`] writes the same grammar (0-based indices, colours
//! as 0-255 integers, positions in shortest round-trip form), so
//! `read(to_bytes(m)) == m` for positions and triangles.
//!
//! This file also holds the small strict-text helpers (`as_text`,
//! `TextLines`, number and count checks) shared by the OFF, OBJ and ASCII
//! PLY readers.

use super::text::{
    as_text, check_count, is_finite_number, is_uint_literal, next_nonblank, parse_f64, parse_u64,
    read_file, snippet, to_u8, tokens, TextLines,
};
use super::{IndexBase, ReadOptions, ReadReport, Warnings};
use crate::error::{Error, Location, Result};
use crate::mesh::Mesh;
use std::fmt::Write as _;
use std::path::Path;

/// The header line [`to_bytes`] writes.
pub const HEADER: &str = "# facecorpus BJUT-3D text export";

/// Every data line of a section (`x y z`, `r g b`, `i j k`) needs at least
/// this many bytes: three one-character tokens, two separators and a newline.
const MIN_LINE_BYTES: u64 = 6;
/// A face line may be shorter: one with fewer than 3 indices (`0 1`, or
/// just `0`) is dropped, not refused.
const MIN_FACE_LINE_BYTES: u64 = 2;

const KW_VERTICES: &str = "Vertices";
const KW_TEXTURE: &str = "Texture";
const KW_FACES: &str = "Faces";

/// Reads a BJUT-3D text export. Positions are returned exactly as written,
/// in the file's vertex order; colours (from a `Texture` section) in [0, 1].
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse(&bytes, path, opts)
}

/// Parses the bytes of a BJUT-3D text export; `path` is used in errors only.
pub fn parse(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    parse_with_report(bytes, path, opts).map(|(m, _)| m)
}

/// [`parse`], also saying what was read and dropped.
pub fn parse_with_report(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    let text = as_text(bytes, path, "BJUT-3D text export")?;
    let mut warnings = Warnings::default();
    let mut lines = TextLines::new(text);
    let (vline, nv) = vertices_line(&mut lines, path, text, opts)?;

    // Vertices.
    let mut positions = Vec::with_capacity(nv);
    for i in 0..nv {
        let (n, l) = data_line(&mut lines, path, i, nv, "vertex", vline)?;
        let t = tokens::<3>(l, path, n, "3 numbers `x y z`")?;
        positions.push([
            parse_f64(t[0], path, n, "x")?,
            parse_f64(t[1], path, n, "y")?,
            parse_f64(t[2], path, n, "z")?,
        ]);
    }

    // Texture (optional), then Faces.
    let (colors, colour_scale, fline, nf) =
        texture_then_faces_line(&mut lines, path, (vline, nv), &mut warnings)?;
    let nf = check_count(
        path,
        fline,
        "faces",
        nf,
        opts.max_triangles,
        "max_triangles",
        MIN_FACE_LINE_BYTES,
        lines.bytes_left(),
    )?;
    let faces_start = lines.clone();
    let raw = read_faces(&mut lines, path, text, (fline, nf), nv, &mut warnings)?;

    // Nothing but blank lines may follow.
    if let Some((n, l)) = next_nonblank(&mut lines) {
        return Err(Error::format(
            path,
            Location::Line(n),
            "end of file after the Faces section",
            format!("`{}`", snippet(l)),
            format!(
                "the Faces count on line {fline} says {nf}; fix it or remove the trailing lines"
            ),
        ));
    }
    let triangles = zero_based(raw, faces_start, path, (fline, nf), nv, opts.index_base)?;
    let report = ReadReport {
        variant: "BJUT text".into(),
        file_vertices: nv as u64,
        file_faces: nf as u64,
        dropped_faces: (nf - triangles.len()) as u64,
        colors: colors
            .is_some()
            .then(|| format!("per vertex (Texture section, {colour_scale})")),
        warnings: warnings.into_messages(),
        ..Default::default()
    };
    Ok((
        Mesh {
            positions,
            triangles,
            colors,
        },
        report,
    ))
}

/// Skips the free header lines up to the first section keyword, which
/// must be `Vertices <count>`; returns its line and the count, checked
/// against the limit and the bytes left.
fn vertices_line(
    lines: &mut TextLines<'_>,
    path: &Path,
    text: &str,
    opts: &ReadOptions,
) -> Result<(usize, usize)> {
    let (vline, vcontent) = loop {
        match lines.next() {
            None => {
                let found = if text.trim().is_empty() {
                    "an empty file".to_string()
                } else {
                    format!("end of file after {} header lines", lines.line_no())
                };
                return Err(Error::format(
                    path,
                    Location::File,
                    "a `Vertices <count>` line",
                    found,
                    "is this a BJUT-3D text export? see schemas/bjut-text.md",
                ));
            }
            Some((n, l)) => {
                if section_keyword(l).is_some() {
                    break (n, l);
                }
            }
        }
    };
    let (kw, nv) = section_line(vcontent, path, vline)?;
    if kw != KW_VERTICES {
        return Err(Error::format(
            path,
            Location::Line(vline),
            "the `Vertices <count>` section first",
            format!("`{}`", snippet(vcontent)),
            "sections come in the order Vertices, Texture (optional), Faces",
        ));
    }
    let nv = check_count(
        path,
        vline,
        "vertices",
        nv,
        opts.max_vertices.min(u32::MAX as usize),
        "max_vertices",
        MIN_LINE_BYTES,
        lines.bytes_left(),
    )?;
    Ok((vline, nv))
}

/// After the vertices (`nv` of them, announced on line `vline`): the
/// optional `Texture` section, read, then the `Faces <count>` line.
/// Returns the colours, their scale, the Faces line and its count.
#[allow(clippy::type_complexity)]
fn texture_then_faces_line(
    lines: &mut TextLines<'_>,
    path: &Path,
    (vline, nv): (usize, usize),
    warnings: &mut Warnings,
) -> Result<(Option<Vec<[f32; 3]>>, &'static str, usize, u64)> {
    let mut colors = None;
    let mut colour_scale = "";
    let mut texture_seen = false;
    loop {
        let Some((n, l)) = next_nonblank(lines) else {
            return Err(Error::format(
                path,
                Location::Line(lines.line_no() + 1),
                "a `Faces <count>` line",
                "end of file",
                "the file is truncated, or the Vertices count is too small",
            ));
        };
        let expected = if !texture_seen {
            "a `Texture <count>` or `Faces <count>` line"
        } else {
            "a `Faces <count>` line"
        };
        let (kw, count) = match section_keyword(l) {
            Some(_) => section_line(l, path, n)?,
            None => {
                return Err(Error::format(
                    path,
                    Location::Line(n),
                    expected,
                    format!("`{}`", snippet(l)),
                    format!(
                        "the Vertices count on line {vline} says {nv}; check that it matches \
                         the number of vertex lines"
                    ),
                ));
            }
        };
        match kw {
            KW_TEXTURE if !texture_seen => {
                texture_seen = true;
                let (c, scale) = read_texture(lines, path, n, count, nv, warnings)?;
                colors = c;
                colour_scale = scale;
            }
            KW_FACES => return Ok((colors, colour_scale, n, count)),
            _ => {
                return Err(Error::format(
                    path,
                    Location::Line(n),
                    expected,
                    format!("`{}`", snippet(l)),
                    "each section appears once, in the order Vertices, Texture (optional), Faces",
                ));
            }
        }
    }
}

/// Reads the `nf` face lines (announced on line `fline`) as written (index
/// base not applied yet); a line of 1 or 2 indices is dropped with a
/// warning.
fn read_faces(
    lines: &mut TextLines<'_>,
    path: &Path,
    text: &str,
    (fline, nf): (usize, usize),
    nv: usize,
    warnings: &mut Warnings,
) -> Result<Vec<[u32; 3]>> {
    let mut raw = Vec::with_capacity(nf);
    for i in 0..nf {
        let (n, l) = data_line(lines, path, i, nf, "face", fline)?;
        let mut it = l.split_whitespace();
        let t = match (it.next(), it.next(), it.next(), it.next()) {
            (Some(a), Some(b), Some(c), None) => [a, b, c],
            (a, b, None, None) => {
                let t: Vec<&str> = [a, b].into_iter().flatten().collect();
                let cut = lines.bytes_left() == 0 && !text.ends_with('\n');
                if cut || !t.iter().all(|x| is_uint_literal(x)) {
                    let hint = if cut {
                        "the file ends in the middle of this line: it is truncated"
                    } else {
                        "each line of this section has a fixed number of fields"
                    };
                    return Err(Error::format(
                        path,
                        Location::Line(n),
                        "3 vertex indices `i j k`",
                        format!("{} fields: `{}`", t.len(), snippet(l)),
                        hint,
                    ));
                }
                warnings.add("short face", || {
                    format!(
                        "line {n}: face {i} has {} vertex indices (a triangle needs 3): dropped",
                        t.len()
                    )
                });
                continue;
            }
            _ => tokens::<3>(l, path, n, "3 vertex indices `i j k`")?,
        };
        let mut tri = [0u32; 3];
        for k in 0..3 {
            let v = parse_u64(t[k], path, n, "a vertex index")?;
            tri[k] = u32::try_from(v).map_err(|_| {
                Error::format(
                    path,
                    Location::Line(n),
                    format!("a vertex index below {nv}"),
                    format!("`{v}`"),
                    "the face refers to a vertex that does not exist",
                )
            })?;
        }
        raw.push(tri);
    }
    Ok(raw)
}

/// The faces `raw` with 0-based indices: the index base decided
/// (`base`; auto: 1-based only when no index is 0 and the largest equals
/// the vertex count) and every index checked against the `nv` vertices,
/// an error naming the face's line (found from `faces_start`).
fn zero_based(
    raw: Vec<[u32; 3]>,
    faces_start: TextLines<'_>,
    path: &Path,
    (fline, nf): (usize, usize),
    nv: usize,
    base: IndexBase,
) -> Result<Vec<[u32; 3]>> {
    let has_zero = raw.iter().flatten().any(|&v| v == 0);
    let max_index = raw.iter().flatten().copied().max().unwrap_or(0);
    let one_based = match base {
        IndexBase::Zero => false,
        IndexBase::One => true,
        IndexBase::Auto => nf > 0 && !has_zero && max_index as usize == nv,
    };
    let (lo, hi) = if one_based {
        (1u64, nv as u64)
    } else {
        (0u64, (nv as u64).saturating_sub(1))
    };
    let bad = raw.iter().enumerate().find_map(|(i, t)| {
        t.iter()
            .find(|&&v| nv == 0 || (v as u64) < lo || (v as u64) > hi)
            .map(|&v| (i, v))
    });
    if let Some((i, v)) = bad {
        let n = nth_face_line(faces_start, i).unwrap_or(fline);
        let base_name = if one_based { "1-based" } else { "0-based" };
        let why = match base {
            IndexBase::Auto => format!(
                "the indices were read as {base_name} (index_base = auto: 1-based only when no index \
                 is 0 and the largest equals the vertex count); set index_base to `zero` or `one` \
                 if that is wrong"
            ),
            _ => format!("index_base forces {base_name} indices"),
        };
        let expected = if nv == 0 {
            "no faces, as there are no vertices".to_string()
        } else {
            format!("{base_name} vertex indices from {lo} to {hi}")
        };
        return Err(Error::format(
            path,
            Location::Line(n),
            expected,
            format!("index `{v}`"),
            why,
        ));
    }
    let off = u32::from(one_based);
    Ok(raw
        .into_iter()
        .map(|t| [t[0] - off, t[1] - off, t[2] - off])
        .collect())
}

/// Reads the `count` lines of a `Texture` section whose keyword is on line
/// `tline`. Integers only (no `.`, `e` or sign other than none; tokens that
/// are not finite numbers do not count) means 0-255; otherwise every value
/// is a float in [0, 1]. A value that is not a number
/// in range drops the section (None, with a warning); the lines must still
/// have 3 fields each. Returns the colours and the scale they were read in.
fn read_texture(
    lines: &mut TextLines<'_>,
    path: &Path,
    tline: usize,
    count: u64,
    nv: usize,
    warnings: &mut Warnings,
) -> Result<(Option<Vec<[f32; 3]>>, &'static str)> {
    if count != nv as u64 {
        return Err(Error::format(
            path,
            Location::Line(tline),
            format!("`Texture {nv}` (one colour per vertex)"),
            format!("`Texture {count}`"),
            "the Texture section must have exactly as many lines as the Vertices section",
        ));
    }
    check_count(
        path,
        tline,
        "colours",
        count,
        usize::MAX,
        "max_vertices",
        MIN_LINE_BYTES,
        lines.bytes_left(),
    )?;
    // First pass: decide between 0-255 integers and 0-1 floats.
    let mut scan = lines.clone();
    let mut integers = true;
    for _ in 0..nv {
        match next_nonblank(&mut scan) {
            Some((_, l)) if section_keyword(l).is_none() => {
                integers &= l
                    .split_whitespace()
                    .filter(|x| is_finite_number(x))
                    .all(is_uint_literal);
            }
            _ => break,
        }
    }
    let (max, range, scale) = if integers {
        (255.0, "an integer from 0 to 255", "0-255")
    } else {
        (
            1.0,
            "a number from 0 to 1 (the section has non-integers, so it is read as 0-1 floats)",
            "0-1",
        )
    };
    let mut colors = Some(Vec::with_capacity(nv));
    for i in 0..nv {
        let (n, l) = data_line(lines, path, i, nv, "colour", tline)?;
        let t = tokens::<3>(l, path, n, "3 colour values `r g b`")?;
        if colors.is_none() {
            continue;
        }
        let mut c = [0f32; 3];
        for k in 0..3 {
            match t[k].parse::<f64>() {
                Ok(v) if (0.0..=max).contains(&v) => {
                    // In f32, so that k/255 reads back as exactly `k as f32 / 255.0`.
                    c[k] = v as f32 / max as f32;
                }
                _ => {
                    warnings.add("colour", || {
                        format!(
                            "line {n}: the colour of vertex {i} has `{}`, not {range}: the Texture section is dropped (the mesh has no colours)",
                            snippet(t[k])
                        )
                    });
                    colors = None;
                    break;
                }
            }
        }
        if let Some(cs) = colors.as_mut() {
            cs.push(c);
        }
    }
    Ok((colors, scale))
}

/// The keyword of a section line, if `line` starts with one.
fn section_keyword(line: &str) -> Option<&'static str> {
    match line.split_whitespace().next()? {
        KW_VERTICES => Some(KW_VERTICES),
        KW_TEXTURE => Some(KW_TEXTURE),
        KW_FACES => Some(KW_FACES),
        _ => None,
    }
}

/// Parses `Keyword <count>`.
fn section_line(line: &str, path: &Path, n: usize) -> Result<(&'static str, u64)> {
    let kw = section_keyword(line).unwrap_or(KW_VERTICES);
    let t: Vec<&str> = line.split_whitespace().collect();
    let count = match t.as_slice() {
        [_, c] => c.parse::<u64>().ok().filter(|_| is_uint_literal(c)),
        _ => None,
    };
    count.map(|c| (kw, c)).ok_or_else(|| {
        Error::format(
            path,
            Location::Line(n),
            format!("`{kw} <count>` with a non-negative integer count"),
            format!("`{}`", snippet(line)),
            "header lines must not begin with the words Vertices, Texture or Faces",
        )
    })
}

/// The next data line of a section (`i` of `count`, keyword on `kline`):
/// blank lines are skipped; end of file or a section keyword is an error.
fn data_line<'a>(
    lines: &mut TextLines<'a>,
    path: &Path,
    i: usize,
    count: usize,
    what: &str,
    kline: usize,
) -> Result<(usize, &'a str)> {
    let hint = || {
        format!("the count on line {kline} says {count} but only {i} {what} lines follow; the file is truncated or the count is wrong")
    };
    match next_nonblank(lines) {
        None => Err(Error::format(
            path,
            Location::Line(lines.line_no() + 1),
            format!("{what} line {} of {count}", i + 1),
            "end of file",
            hint(),
        )),
        Some((n, l)) if section_keyword(l).is_some() => Err(Error::format(
            path,
            Location::Line(n),
            format!("{what} line {} of {count}", i + 1),
            format!("`{}`", snippet(l)),
            hint(),
        )),
        Some(x) => Ok(x),
    }
}

/// The line number of the `i`-th (0-based) face kept from `lines` (the
/// non-blank lines with 3 or more fields: shorter ones were dropped).
fn nth_face_line(mut lines: TextLines<'_>, i: usize) -> Option<usize> {
    let mut k = 0;
    while let Some((n, l)) = next_nonblank(&mut lines) {
        if l.split_whitespace().nth(2).is_none() {
            continue;
        }
        if k == i {
            return Some(n);
        }
        k += 1;
    }
    None
}

/// Writes `mesh` as a BJUT-3D text export: the [`HEADER`] line, `Vertices`,
/// `Texture` (colours as 0-255 integers, only when the mesh has colours) and
/// `Faces` with 0-based indices. Positions use Rust's shortest round-trip
/// formatting, so they read back bit for bit (non-finite values would be
/// written as `NaN`/`inf` and refused by the reader).
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    let mut s = String::with_capacity(32 * mesh.positions.len() + 24 * mesh.triangles.len() + 64);
    s.push_str(HEADER);
    s.push('\n');
    let _ = writeln!(s, "{KW_VERTICES} {}", mesh.positions.len());
    for p in &mesh.positions {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    if let Some(colors) = &mesh.colors {
        let _ = writeln!(s, "{KW_TEXTURE} {}", colors.len());
        for c in colors {
            let _ = writeln!(s, "{} {} {}", to_u8(c[0]), to_u8(c[1]), to_u8(c[2]));
        }
    }
    let _ = writeln!(s, "{KW_FACES} {}", mesh.triangles.len());
    for t in &mesh.triangles {
        let _ = writeln!(s, "{} {} {}", t[0], t[1], t[2]);
    }
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_support::Reader;
    use std::path::PathBuf;

    fn p() -> PathBuf {
        PathBuf::from("/scans/face01.txt")
    }

    const READER: Reader = Reader {
        parse,
        path: "/scans/face01.txt",
    };

    fn opts() -> ReadOptions {
        ReadOptions::default()
    }

    fn parse_str(s: &str) -> Result<Mesh> {
        parse(s.as_bytes(), &p(), &opts())
    }

    /// The error message of parsing `s`, checked to name the file.
    fn err(s: &str) -> String {
        READER.refuses(s.as_bytes(), &ReadOptions::default(), &[])
    }

    const GOOD: &str = "Beijing University of Technology\n\
                        Multimedia and Intelligent Software Technology\n\
                        \n\
                        Vertices 4\n\
                        0 0 0\n\
                        1.5 0 -2\n\
                        0 1 0.25\n\
                        0 0 1\n\
                        Texture 4\n\
                        255 0 0\n\
                        0 255 0\n\
                        0 0 255\n\
                        10 20 30\n\
                        Faces 2\n\
                        0 1 2\n\
                        0 2 3\n";

    fn sample_mesh() -> Mesh {
        Mesh {
            positions: vec![
                [0.1, -0.2, 1e-7],
                [123456.789012345, 1.0 / 3.0, -0.0],
                [f64::MIN_POSITIVE, 1e300, -7.25],
                [2.0f64.sqrt(), std::f64::consts::PI, 42.0],
            ],
            triangles: vec![[0, 1, 2], [3, 2, 1], [0, 3, 1]],
            colors: Some(vec![
                [0.0, 1.0, 128.0 / 255.0],
                [1.0 / 255.0, 254.0 / 255.0, 129.0 / 255.0],
                [17.0 / 255.0, 34.0 / 255.0, 51.0 / 255.0],
                [1.0, 1.0, 1.0],
            ]),
        }
    }

    #[test]
    fn reads_header_texture_and_faces() {
        let m = parse_str(GOOD).unwrap();
        assert_eq!(m.positions[1], [1.5, 0.0, -2.0]);
        assert_eq!(m.positions[2], [0.0, 1.0, 0.25]);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        let c = m.colors.unwrap();
        assert_eq!(c[0], [1.0, 0.0, 0.0]);
        assert_eq!(c[3], [10.0 / 255.0, 20.0 / 255.0, 30.0 / 255.0]);
    }

    #[test]
    fn round_trip_is_exact_with_colours() {
        let m = sample_mesh();
        let bytes = to_bytes(&m);
        assert!(bytes.starts_with(HEADER.as_bytes()));
        let back = parse(&bytes, &p(), &opts()).unwrap();
        assert_eq!(back.positions.len(), m.positions.len());
        for (a, b) in back.positions.iter().zip(&m.positions) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
        assert_eq!(back, m);
        // Without colours, and with forced 0-based indices.
        let mut m2 = m.clone();
        m2.colors = None;
        let o = ReadOptions {
            index_base: IndexBase::Zero,
            ..opts()
        };
        assert_eq!(parse(&to_bytes(&m2), &p(), &o).unwrap(), m2);
    }

    #[test]
    fn round_trip_keeps_order_when_last_vertex_is_used() {
        // Max index = n-1 with a 0 present: Auto must stay 0-based.
        let m = Mesh::new(
            vec![[1., 2., 3.], [4., 5., 6.], [7., 8., 9.]],
            vec![[2, 1, 0]],
        );
        assert_eq!(parse(&to_bytes(&m), &p(), &opts()).unwrap(), m);
    }

    #[test]
    fn float_texture_is_read_as_unit_range() {
        let s = "Vertices 1\n0 0 0\nTexture 1\n0.5 1 0\nFaces 0\n";
        let m = parse_str(s).unwrap();
        assert_eq!(m.colors.unwrap()[0], [0.5, 1.0, 0.0]);
        // 255 in a float section: the colours are dropped, with a warning.
        let (m, r) = parse_with_report(
            b"Vertices 2\n0 0 0\n1 1 1\nTexture 2\n0.5 1 0\n255 0 0\nFaces 0\n",
            &p(),
            &opts(),
        )
        .unwrap();
        assert!(m.colors.is_none());
        assert_eq!(r.warnings, ["line 6: the colour of vertex 1 has `255`, not a number from 0 to 1 (the section has non-integers, so it is read as 0-1 floats): the Texture section is dropped (the mesh has no colours)"]);
    }

    #[test]
    fn index_base_auto_and_forced() {
        let one = "Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 1\n1 2 3\n";
        assert_eq!(parse_str(one).unwrap().triangles, vec![[0, 1, 2]]);
        let zero = "Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 1\n0 1 2\n";
        assert_eq!(parse_str(zero).unwrap().triangles, vec![[0, 1, 2]]);
        // Forced 1-based on a file with a 0 index.
        let o = ReadOptions {
            index_base: IndexBase::One,
            ..opts()
        };
        let e = parse(zero.as_bytes(), &p(), &o).unwrap_err().to_string();
        assert!(e.contains("line 6") && e.contains("1-based"), "{e}");
        // Forced 0-based on a 1-based file: index 3 is out of range.
        let o = ReadOptions {
            index_base: IndexBase::Zero,
            ..opts()
        };
        let e = parse(one.as_bytes(), &p(), &o).unwrap_err().to_string();
        assert!(e.contains("line 6") && e.contains("`3`"), "{e}");
        // Auto, out of range: a 0 is present, so it is 0-based and 3 is too big.
        let e = err("Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 2\n0 1 2\n\n1 2 3\n");
        assert!(e.contains("line 8") && e.contains("index_base"), "{e}");
    }

    #[test]
    fn bad_token_counts_and_numbers() {
        let e = err("Vertices 2\n0 0 0\n1 2\nFaces 0\n");
        assert!(e.contains("line 3") && e.contains("2 fields"), "{e}");
        let e = err("Vertices 1\n0 0 0 4\nFaces 0\n");
        assert!(e.contains("line 2") && e.contains("4 fields"), "{e}");
        let e = err("Vertices 1\n0 x 0\nFaces 0\n");
        assert!(e.contains("line 2") && e.contains("`x`"), "{e}");
        let e = err("Vertices 1\n0 NaN 0\nFaces 0\n");
        assert!(e.contains("line 2") && e.contains("finite"), "{e}");
        let e = err("Vertices 1\n0 inf 0\nFaces 0\n");
        assert!(e.contains("line 2") && e.contains("finite"), "{e}");
        let e = err("Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 1\n0 1 -2\n");
        assert!(e.contains("line 6") && e.contains("`-2`"), "{e}");
        let e = err("Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 1\n0 1 2.0\n");
        assert!(e.contains("line 6"), "{e}");
        let e = err("Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 1\n0 1 99999999999\n");
        assert!(e.contains("line 6"), "{e}");
        let e = err("Vertices x\n0 0 0\n");
        assert!(
            e.contains("line 1") && e.contains("Vertices <count>"),
            "{e}"
        );
        let (m, r) = parse_with_report(
            b"Vertices 1\n0 0 0\nTexture 1\n300 0 0\nFaces 0\n",
            &p(),
            &opts(),
        )
        .unwrap();
        assert!(m.colors.is_none());
        assert!(
            r.warnings[0].starts_with(
                "line 4: the colour of vertex 0 has `300`, not an integer from 0 to 255"
            ),
            "{:?}",
            r.warnings
        );
    }

    #[test]
    fn truncated_and_miscounted_files() {
        let e = err("Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 2\n0    1    2\n");
        assert!(e.contains("line 7") && e.contains("end of file"), "{e}");
        let e = err("Vertices 3\n0 0 0\n1 0 0\n0 1 0\n");
        assert!(e.contains("line 5") && e.contains("Faces <count>"), "{e}");
        // Fewer vertex lines than announced: the Faces line comes too early.
        let e = err("Vertices 3\n0 0 0\n1 0 0\nFaces 0\n0 0 0\n0 0 0\n");
        assert!(
            e.contains("line 4") && e.contains("vertex line 3 of 3"),
            "{e}"
        );
        // More vertex lines than announced.
        let e = err("Vertices 1\n0 0 0\n1 0 0\nFaces 0\n");
        assert!(e.contains("line 3") && e.contains("Texture <count>"), "{e}");
        let e = err("Vertices 1\n0 0 0\nTexture 2\n1 1 1\n1 1 1\nFaces 0\n");
        assert!(
            e.contains("line 3") && e.contains("one colour per vertex"),
            "{e}"
        );
        let e = err("Vertices 1\n0 0 0\nFaces 0\nsomething else\n");
        assert!(
            e.contains("line 4") && e.contains("end of file after the Faces"),
            "{e}"
        );
        let e = err("Vertices 1\n0 0 0\nFaces 0\nTexture 1\n1 1 1\n");
        assert!(e.contains("line 4"), "{e}");
        let e = err("Faces 0\n");
        assert!(e.contains("line 1") && e.contains("Vertices"), "{e}");
        let e = err("");
        assert!(e.contains("empty file"), "{e}");
        let e = err("only a header\nand more header\n");
        assert!(e.contains("Vertices"), "{e}");
    }

    #[test]
    fn counts_beyond_limits_or_file_size_fail_before_allocating() {
        // A count the file cannot hold: refused without allocating 10^15 entries.
        let e = err("Vertices 1000000\n0 0 0\n");
        assert!(e.contains("line 1") && e.contains("bytes"), "{e}");
        let e = err("Vertices 1\n0 0 0\nFaces 18446744073709551615\n");
        assert!(e.contains("line 3"), "{e}");
        READER.over_limits(
            GOOD.as_bytes(),
            (2, "line 4"),
            (1, "line 14", "max_triangles"),
        );
    }

    #[test]
    fn binary_garbage_is_refused_at_its_byte() {
        let mut b = b"Vertices 1\n0 0 0\n".to_vec();
        b.extend_from_slice(&[0xff, 0xfe, 0x00]);
        READER.refuses_garbage((&b, 17), (b"Vertices 1\n0 0\x000\n", 14));
    }

    #[test]
    fn crlf_and_blank_lines_are_accepted() {
        let s = GOOD
            .replace('\n', "\r\n")
            .replace("Faces 2\r\n", "\r\nFaces 2\r\n\r\n");
        let m = parse_str(&s).unwrap();
        assert_eq!(m, parse_str(GOOD).unwrap());
    }

    #[test]
    fn no_panic_on_arbitrary_prefixes() {
        READER.every_prefix(&to_bytes(&sample_mesh()));
    }

    /// The example in `schemas/bjut-text.md` reads as the document says.
    #[test]
    fn schema_example_parses() {
        let doc_path = concat!(env!("CARGO_MANIFEST_DIR"), "/schemas/bjut-text.md");
        let doc = std::fs::read_to_string(doc_path)
            .unwrap_or_else(|e| panic!("cannot read {doc_path}: {e}"));
        let ex = &doc[doc.find("## Example").expect("no example section")..];
        let start = ex.find("```text\n").expect("no text block") + 8;
        let len = ex[start..].find("```").expect("unterminated block");
        let m = parse_str(&ex[start..start + len]).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.positions[2], [0.5, 5.0, 118.125]);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [1, 3, 2]]);
        assert_eq!(
            m.colors.unwrap()[0],
            [201.0 / 255.0, 160.0 / 255.0, 140.0 / 255.0]
        );
    }

    #[test]
    fn read_names_a_missing_file() {
        let e = read(Path::new("/nonexistent/x.txt"), &opts())
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/x.txt"), "{e}");
    }
}
