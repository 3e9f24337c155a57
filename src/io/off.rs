//! OFF meshes (Geomview's Object File Format) and their variants.
//!
//! Accepted grammar (one record per line, `#` starts a comment that runs to
//! the end of the line anywhere, blank lines are ignored):
//!
//! ```text
//! [ST][C][N][4][n]OFF             header keyword (the counts may follow on its line,
//!                                 even glued to it: `OFF8 6 12`)
//! [ndim]                          nOFF only: the space dimension, which must be 3
//! nv nf ne                        three non-negative integers; ne is ignored
//! x y z [w] [nx ny nz] [r g b [a]] [s t]
//!                                 nv vertex lines: w with 4, the normal with N,
//!                                 the colour with C, texture coordinates with ST
//! n i0 i1 ... i(n-1) [colour]     nf face lines, 0-based indices; the colour is
//!                                 0, 1 (a colour-map index), 3 or 4 values
//! ```
//!
//! The prefix letters may come in any order, each at most once (`CNOFF`,
//! `NCOFF`, `STCOFF` ...). Positions are returned exactly as written (with
//! `4`, divided by w when w is not 1; w = 0 is an error). Vertex colours
//! are 0-255 integers when every colour value in the file is an integer
//! (values that are not finite numbers do not count), otherwise 0-1 floats; alpha is checked and dropped. Normals and texture
//! coordinates are checked and not kept (the stages compute their own
//! normals); face colours are not kept. A face with n > 3 vertices is
//! fan-triangulated around its first vertex: (i0, i1, i2), (i0, i2, i3), ...
//!
//! Tolerated with a warning ([`parse_with_report`]): a colour that is not a
//! number in range drops the vertex colours, a non-finite normal the
//! normals, a non-finite texture coordinate the texture coordinates; a face
//! with fewer than 3 vertices is dropped. Refused with an error naming the
//! line: a vertex or face line with the wrong number of fields, a
//! non-finite position, an index out of range, a file shorter than its
//! counts or with anything after the last face, and binary OFF. Counts are
//! checked against the [`ReadOptions`] limits and the file size before
//! allocating.

use super::text::{
    as_text, check_limit, divide_by_weight, is_finite_number, is_uint_literal, parse_f64,
    parse_u64, read_file, snippet, to_u8, TextLines,
};
use super::{ReadOptions, ReadReport, Warnings};
use crate::error::{Error, Location, Result};
use crate::mesh::Mesh;
use std::fmt::Write as _;
use std::path::Path;

/// Smallest vertex line: `0 0 0\n`.
const MIN_VERTEX_BYTES: u64 = 6;
/// Smallest face line: `0\n` (a face dropped for having no vertex).
const MIN_FACE_BYTES: u64 = 2;

/// Reads an OFF file (any variant), keeping the file's vertex order and
/// exact positions; polygons are fan-triangulated.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse(&bytes, path, opts)
}

/// The next line with content, comments and surrounding blanks removed.
fn next_record<'a>(lines: &mut TextLines<'a>) -> Option<(usize, &'a str)> {
    for (n, l) in lines.by_ref() {
        let l = match l.find('#') {
            Some(i) => &l[..i],
            None => l,
        }
        .trim();
        if !l.is_empty() {
            return Some((n, l));
        }
    }
    None
}

/// The next record, which must exist (`what`, after line `after`).
fn need_line<'a>(
    lines: &mut TextLines<'a>,
    path: &Path,
    after: usize,
    what: &str,
) -> Result<(usize, &'a str)> {
    next_record(lines).ok_or_else(|| {
        Error::format(
            path,
            Location::Line(after + 1),
            what.to_string(),
            "end of file",
            "the file is truncated",
        )
    })
}

/// What the header keyword's prefix letters announce.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Variant {
    /// `ST`: texture coordinates per vertex.
    st: bool,
    /// `C`: a colour per vertex.
    c: bool,
    /// `N`: a normal per vertex.
    n: bool,
    /// `4`: homogeneous coordinates (x y z w).
    four: bool,
    /// `n`: the dimension follows the keyword.
    ndim: bool,
}

/// The variant of a header keyword such as `CNOFF` and the digits glued
/// after `OFF` (the vertex count of `OFF8 6 12`), or None.
fn keyword(tok: &str) -> Option<(Variant, &str)> {
    let i = tok.find("OFF")?;
    let (mut prefix, digits) = (&tok[..i], &tok[i + 3..]);
    if !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let mut v = Variant::default();
    while !prefix.is_empty() {
        let (flag, len) = if prefix.starts_with("ST") {
            (&mut v.st, 2)
        } else {
            match prefix.as_bytes()[0] {
                b'C' => (&mut v.c, 1),
                b'N' => (&mut v.n, 1),
                b'4' => (&mut v.four, 1),
                b'n' => (&mut v.ndim, 1),
                _ => return None,
            }
        };
        if *flag {
            return None;
        }
        *flag = true;
        prefix = &prefix[len..];
    }
    Some((v, digits))
}

/// Parses the bytes of an OFF file; `path` is used in errors only.
pub fn parse(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    parse_with_report(bytes, path, opts).map(|(m, _)| m)
}

/// Refuses binary OFF (`OFF BINARY`) by its first line, before the body
/// is taken for corrupt text.
fn refuse_binary(bytes: &[u8], path: &Path) -> Result<()> {
    let head = &bytes[..bytes.len().min(256)];
    let first = head.split(|&b| b == b'\n').next().unwrap_or_default();
    let first = String::from_utf8_lossy(first);
    let mut words = first
        .split('#')
        .next()
        .unwrap_or_default()
        .split_whitespace();
    if let (Some(k), Some("BINARY")) = (words.next(), words.next()) {
        if keyword(k).is_some() {
            return Err(Error::format(
                path,
                Location::Line(1),
                "a text OFF file",
                format!("`{}`", snippet(&first)),
                "binary OFF is not read; convert the file to text OFF or PLY (e.g. with MeshLab)",
            ));
        }
    }
    Ok(())
}

/// [`parse`], also saying what was read and dropped.
pub fn parse_with_report(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    refuse_binary(bytes, path)?;
    let text = as_text(bytes, path, "OFF file")?;
    let mut lines = TextLines::new(text);
    let head = read_header(&mut lines, path, opts)?;
    let layout = VertexLayout::of(head.var);
    let integers = integer_colours(lines.clone(), &head, &layout);
    let mut warnings = Warnings::default();
    let vertices = read_vertices(&mut lines, path, &head, &layout, integers, &mut warnings)?;
    let faces = read_faces(&mut lines, path, opts, &head, &mut warnings)?;
    let Header {
        name,
        nv,
        nf,
        cline,
        ..
    } = head;
    if let Some((n, l)) = next_record(&mut lines) {
        return Err(Error::format(
            path,
            Location::Line(n),
            "end of file after the last face",
            format!("`{}`", snippet(l)),
            format!("the counts on line {cline} announce {nv} vertices and {nf} faces; fix them or remove the trailing lines"),
        ));
    }
    let scale = if integers { "0-255" } else { "0-1" };
    let mut report = ReadReport {
        variant: name.to_string(),
        file_vertices: nv as u64,
        file_faces: nf as u64,
        polygons: faces.polygons,
        dropped_faces: faces.dropped,
        colors: vertices
            .colors
            .is_some()
            .then(|| format!("per vertex ({name}, {scale})")),
        normals: vertices.normals_ok.then(|| format!("per vertex ({name})")),
        texture_coordinates: vertices.st_ok.then(|| format!("per vertex ({name})")),
        warnings: warnings.into_messages(),
        ..Default::default()
    };
    if faces.face_colours {
        report.ignored.push("face colours".into());
    }
    Ok((
        Mesh {
            positions: vertices.positions,
            triangles: faces.triangles,
            colors: vertices.colors,
        },
        report,
    ))
}

/// The header of an OFF file: keyword, dimension and counts.
struct Header<'a> {
    /// The keyword without counts glued to it (`OFF`, `COFF` ...).
    name: &'a str,
    var: Variant,
    nv: usize,
    nf: usize,
    /// The line of the counts.
    cline: usize,
}

/// Reads the keyword line, the dimension of an `nOFF` file and the counts
/// (on the keyword's line or the next), checked against the limits and the
/// bytes left.
fn read_header<'a>(
    lines: &mut TextLines<'a>,
    path: &Path,
    opts: &ReadOptions,
) -> Result<Header<'a>> {
    let Some((hline, header)) = next_record(lines) else {
        return Err(Error::format(
            path,
            Location::File,
            "an `OFF` header (or COFF, NOFF, STOFF ...)",
            "a file without content",
            "the file is empty or holds only comments",
        ));
    };
    let mut words = header.split_whitespace();
    let kw = words.next().unwrap_or_default();
    let Some((var, glued)) = keyword(kw) else {
        let hint = if kw.contains("OFF") {
            "the keyword is [ST][C][N][4][n]OFF, each prefix letter at most once"
        } else {
            "is this an OFF file? the first line must be `OFF` (or COFF, NOFF, STOFF ...)"
        };
        return Err(Error::format(
            path,
            Location::Line(hline),
            "an `OFF` header (or COFF, NOFF, STOFF ...)",
            format!("`{}`", snippet(header)),
            hint,
        ));
    };
    let name = &kw[..kw.len() - glued.len()];
    let mut nums: Vec<&str> = Vec::new();
    if !glued.is_empty() {
        nums.push(glued);
    }
    nums.extend(words);
    let mut cline = hline;
    if var.ndim {
        if nums.is_empty() {
            let (n, l) = need_line(lines, path, cline, "the dimension line of an nOFF file")?;
            cline = n;
            nums.extend(l.split_whitespace());
        }
        let dim = parse_u64(nums[0], path, cline, "the dimension")?;
        if dim != 3 {
            return Err(Error::format(
                path,
                Location::Line(cline),
                "the dimension 3 (facecorpus reads 3D meshes)",
                format!("`{dim}`"),
                "convert the file to a 3D OFF",
            ));
        }
        nums.remove(0);
    }
    if nums.is_empty() {
        let (n, l) = need_line(lines, path, cline, "the counts line `nv nf ne`")?;
        cline = n;
        nums.extend(l.split_whitespace());
    }
    let (nv, nf) = counts(&nums, lines, path, cline, opts)?;
    Ok(Header {
        name,
        var,
        nv,
        nf,
        cline,
    })
}

/// The vertex and face counts of the counts line `nums` (line `cline`),
/// checked against the limits and the bytes left in `lines`.
fn counts(
    nums: &[&str],
    lines: &TextLines<'_>,
    path: &Path,
    cline: usize,
    opts: &ReadOptions,
) -> Result<(usize, usize)> {
    if nums.len() != 3 {
        return Err(Error::format(
            path,
            Location::Line(cline),
            "the counts line `nv nf ne` (three integers)",
            format!("{} fields: `{}`", nums.len(), snippet(&nums.join(" "))),
            "write the vertex, face and edge counts (the edge count may be 0)",
        ));
    }
    let nv = parse_u64(nums[0], path, cline, "the vertex count")?;
    let nf = parse_u64(nums[1], path, cline, "the face count")?;
    parse_u64(nums[2], path, cline, "the edge count")?;
    let nv = check_limit(
        path,
        Location::Line(cline),
        "vertices",
        nv,
        opts.max_vertices.min(u32::MAX as usize),
        "max_vertices",
    )?;
    let nf = check_limit(
        path,
        Location::Line(cline),
        "faces",
        nf,
        opts.max_triangles,
        "max_triangles",
    )?;
    let need = (nv as u64)
        .saturating_mul(MIN_VERTEX_BYTES)
        .saturating_add((nf as u64).saturating_mul(MIN_FACE_BYTES));
    let left = lines.bytes_left();
    if need > left.saturating_add(1) {
        return Err(Error::format(
            path,
            Location::Line(cline),
            format!("room for {nv} vertices and {nf} faces (at least {need} bytes)"),
            format!("only {left} bytes after this line"),
            "the counts are wrong or the file is truncated",
        ));
    }
    Ok((nv, nf))
}

/// Where the values of a vertex line are, for a keyword's variant.
struct VertexLayout {
    var: Variant,
    normal_at: usize,
    colour_at: usize,
    /// Values before the colour and the texture coordinates.
    fixed: usize,
    /// The layout, for messages.
    text: String,
}

impl VertexLayout {
    fn of(var: Variant) -> VertexLayout {
        let pos = if var.four { 4 } else { 3 };
        let colour_at = pos + if var.n { 3 } else { 0 };
        VertexLayout {
            var,
            normal_at: pos,
            colour_at,
            fixed: colour_at + if var.st { 2 } else { 0 },
            text: format!(
                "`x y z{}{}{}{}`",
                if var.four { " w" } else { "" },
                if var.n { " nx ny nz" } else { "" },
                if var.c { " r g b [a]" } else { "" },
                if var.st { " s t" } else { "" }
            ),
        }
    }

    /// The colour values of a vertex line of `len` fields: (start, count).
    fn colour_span(&self, len: usize) -> Option<(usize, usize)> {
        let c = len.checked_sub(self.fixed)?;
        match (self.var.c, c) {
            (true, 3 | 4) => Some((self.colour_at, c)),
            (false, 0) => Some((self.colour_at, 0)),
            _ => None,
        }
    }
}

/// With colours, whether they are 0-255 integers (else 0-1 floats),
/// decided over the whole file.
fn integer_colours(mut scan: TextLines<'_>, head: &Header, layout: &VertexLayout) -> bool {
    let mut integers = true;
    if head.var.c {
        for _ in 0..head.nv {
            match next_record(&mut scan) {
                Some((_, l)) => {
                    let t: Vec<&str> = l.split_whitespace().collect();
                    if let Some((a, k)) = layout.colour_span(t.len()) {
                        integers &= t[a..a + k]
                            .iter()
                            .filter(|x| is_finite_number(x))
                            .all(|x| is_uint_literal(x));
                    }
                }
                None => break,
            }
        }
    }
    integers
}

/// The vertices read, and which optional data survived.
struct Vertices {
    positions: Vec<[f64; 3]>,
    colors: Option<Vec<[f32; 3]>>,
    normals_ok: bool,
    st_ok: bool,
}

/// Reads the `head.nv` vertex lines.
fn read_vertices(
    lines: &mut TextLines<'_>,
    path: &Path,
    head: &Header,
    layout: &VertexLayout,
    integers: bool,
    warnings: &mut Warnings,
) -> Result<Vertices> {
    let (nv, cline, var) = (head.nv, head.cline, head.var);
    let cmax: f64 = if integers { 255.0 } else { 1.0 };
    let mut out = Vertices {
        positions: Vec::with_capacity(nv),
        colors: var.c.then(|| Vec::with_capacity(nv)),
        normals_ok: var.n,
        st_ok: var.st,
    };
    let mut t: Vec<&str> = Vec::new();
    for i in 0..nv {
        let Some((n, l)) = next_record(lines) else {
            return Err(truncated(path, lines, "vertex", i, nv, cline));
        };
        t.clear();
        t.extend(l.split_whitespace());
        let Some((ca, ck)) = layout.colour_span(t.len()) else {
            return Err(Error::format(
                path,
                Location::Line(n),
                format!("vertex {} of {nv}: {}", i + 1, layout.text),
                format!("{} fields: `{}`", t.len(), snippet(l)),
                format!("the counts on line {cline} announce {nv} vertices; check them"),
            ));
        };
        out.positions.push(position(&t, var, path, n)?);
        let finite = |s: &[&str]| s.iter().all(|x| x.parse::<f64>().is_ok_and(f64::is_finite));
        let normal_at = layout.normal_at;
        if out.normals_ok && !finite(&t[normal_at..normal_at + 3]) {
            out.normals_ok = false;
            warnings.add("normal", || {
                format!(
                    "line {n}: the normal of vertex {i} is `{}`, not three finite numbers: the file's normals are dropped",
                    t[normal_at..normal_at + 3].join(" ")
                )
            });
        }
        if out.st_ok && !finite(&t[t.len() - 2..]) {
            out.st_ok = false;
            warnings.add("texture", || {
                format!(
                    "line {n}: the texture coordinates of vertex {i} are `{}`, not two finite numbers: the file's texture coordinates are dropped",
                    t[t.len() - 2..].join(" ")
                )
            });
        }
        if let Some(cs) = out.colors.as_mut() {
            let mut c = [0f32; 3];
            let bad =
                t[ca..ca + ck]
                    .iter()
                    .enumerate()
                    .find_map(|(k, tok)| match tok.parse::<f64>() {
                        Ok(v) if (0.0..=cmax).contains(&v) => {
                            if k < 3 {
                                c[k] = v as f32 / cmax as f32;
                            }
                            None
                        }
                        _ => Some(*tok),
                    });
            match bad {
                None => cs.push(c),
                Some(tok) => {
                    let range = if integers {
                        "a number from 0 to 255"
                    } else {
                        "a number from 0 to 1 (the file has non-integer colours, so all are read as 0-1 floats)"
                    };
                    warnings.add("colour", || {
                        format!(
                            "line {n}: the colour of vertex {i} has `{}`, not {range}: the vertex colours are dropped",
                            snippet(tok)
                        )
                    });
                    out.colors = None;
                }
            }
        }
    }
    Ok(out)
}

/// The position of the vertex line `t` (line `n`), divided by its weight
/// in a 4OFF file.
fn position(t: &[&str], var: Variant, path: &Path, n: usize) -> Result<[f64; 3]> {
    let mut p = [
        parse_f64(t[0], path, n, "x")?,
        parse_f64(t[1], path, n, "y")?,
        parse_f64(t[2], path, n, "z")?,
    ];
    if var.four {
        p = divide_by_weight(
            p,
            t[3],
            path,
            n,
            "4OFF positions are divided by w; fix the vertex",
        )?;
    }
    Ok(p)
}

/// The faces read, fan-triangulated.
struct Faces {
    triangles: Vec<[u32; 3]>,
    /// Faces of more than 3 vertices.
    polygons: u64,
    /// Faces of fewer than 3 vertices (dropped).
    dropped: u64,
    /// Some face carries a colour (not kept).
    face_colours: bool,
}

/// Reads the `head.nf` face lines.
fn read_faces(
    lines: &mut TextLines<'_>,
    path: &Path,
    opts: &ReadOptions,
    head: &Header,
    warnings: &mut Warnings,
) -> Result<Faces> {
    let (nv, nf, cline) = (head.nv, head.nf, head.cline);
    let mut out = Faces {
        triangles: Vec::with_capacity(nf),
        polygons: 0,
        dropped: 0,
        face_colours: false,
    };
    let mut t: Vec<&str> = Vec::new();
    let mut idx: Vec<u32> = Vec::new();
    for i in 0..nf {
        let Some((n, l)) = next_record(lines) else {
            return Err(truncated(path, lines, "face", i, nf, cline));
        };
        t.clear();
        t.extend(l.split_whitespace());
        let k = parse_u64(t[0], path, n, "the face's vertex count")?;
        let extra = (t.len() as u64).saturating_sub(1).checked_sub(k);
        if !matches!(extra, Some(0 | 1 | 3 | 4)) {
            return Err(Error::format(
                path,
                Location::Line(n),
                format!(
                    "face {} of {nf}: {k} vertex indices (optionally followed by a colour of 1, 3 or 4 values)",
                    i + 1
                ),
                format!("{} fields after the count: `{}`", t.len() - 1, snippet(l)),
                format!(
                    "the counts on line {cline} announce {nv} vertices and {nf} faces; check them"
                ),
            ));
        }
        let k = k as usize;
        idx.clear();
        for tok in &t[1..=k] {
            let v = parse_u64(tok, path, n, "a vertex index")?;
            if v >= nv as u64 {
                return Err(Error::format(
                    path,
                    Location::Line(n),
                    format!("0-based vertex indices below {nv}"),
                    format!("index `{v}`"),
                    "the face refers to a vertex that does not exist",
                ));
            }
            idx.push(v as u32);
        }
        if t.len() > k + 1 {
            out.face_colours = true;
            if !t[k + 1..].iter().all(|x| x.parse::<f64>().is_ok()) {
                warnings.add("face colour", || {
                    format!(
                        "line {n}: the colour of face {i} is `{}`, not numbers: ignored (face colours are not kept)",
                        snippet(&t[k + 1..].join(" "))
                    )
                });
            }
        }
        if k < 3 {
            out.dropped += 1;
            warnings.add("short face", || {
                format!("line {n}: face {i} has {k} vertices (a face needs 3 or more): dropped")
            });
            continue;
        }
        let triangles = &mut out.triangles;
        if triangles.len() + (k - 2) > opts.max_triangles {
            return Err(Error::format(
                path,
                Location::Line(n),
                format!(
                    "at most {} triangles after triangulation (the `max_triangles` read limit)",
                    opts.max_triangles
                ),
                format!("{} triangles", triangles.len() + (k - 2)),
                "raise `max_triangles` if the file really is this large",
            ));
        }
        if k > 3 {
            out.polygons += 1;
        }
        for j in 1..k - 1 {
            triangles.push([idx[0], idx[j], idx[j + 1]]);
        }
    }
    Ok(out)
}

fn truncated(
    path: &Path,
    lines: &TextLines<'_>,
    what: &str,
    i: usize,
    count: usize,
    cline: usize,
) -> Error {
    Error::format(
        path,
        Location::Line(lines.line_no() + 1),
        format!("{what} {} of {count}", i + 1),
        "end of file",
        format!("the counts on line {cline} say {count} {what}s; the file is truncated or they are wrong"),
    )
}

/// Writes `mesh` as OFF, or as COFF (`x y z r g b a`, 0-255 integers, alpha
/// 255) when it has colours. Faces are written as `3 i j k`. Positions use
/// shortest round-trip formatting, so they read back bit for bit.
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    if mesh.colors.is_none() {
        return to_bytes_with_triangles(
            &mesh.positions,
            mesh.triangles.len(),
            &triangle_lines(&mesh.triangles),
        );
    }
    let mut s = String::with_capacity(32 * mesh.positions.len() + 24 * mesh.triangles.len() + 32);
    s.push_str("COFF\n");
    let _ = writeln!(s, "{} {} 0", mesh.positions.len(), mesh.triangles.len());
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(s, "{} {} {}", p[0], p[1], p[2]);
        if let Some(colors) = &mesh.colors {
            let c = colors.get(i).copied().unwrap_or([0.0; 3]);
            let _ = write!(s, " {} {} {} 255", to_u8(c[0]), to_u8(c[1]), to_u8(c[2]));
        }
        s.push('\n');
    }
    s.push_str(&String::from_utf8_lossy(&triangle_lines(&mesh.triangles)));
    s.into_bytes()
}

/// The triangle lines of an OFF file (`3 a b c`, one per triangle), made
/// once for many meshes of one topology ([`to_bytes_with_triangles`]).
pub fn triangle_lines(triangles: &[[u32; 3]]) -> Vec<u8> {
    let mut s = String::with_capacity(24 * triangles.len());
    for t in triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s.into_bytes()
}

/// The bytes [`to_bytes`] gives for a mesh without colours of these
/// `positions` and `n_triangles` triangles whose lines are `lines` (from
/// [`triangle_lines`]).
pub fn to_bytes_with_triangles(
    positions: &[[f64; 3]],
    n_triangles: usize,
    lines: &[u8],
) -> Vec<u8> {
    let mut s = String::with_capacity(32 * positions.len() + 32);
    s.push_str("OFF\n");
    let _ = writeln!(s, "{} {} 0", positions.len(), n_triangles);
    for p in positions {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    let mut out = s.into_bytes();
    out.extend_from_slice(lines);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_support::Reader;
    use std::path::PathBuf;

    #[test]
    fn triangle_lines_made_once_give_the_same_bytes() {
        let mesh = Mesh {
            positions: vec![[0.0, 1.5, -2.25], [1e-7, 3.0, 1e9], [0.1, 0.2, 0.3]],
            triangles: vec![[0, 1, 2], [2, 1, 0]],
            colors: None,
        };
        let lines = triangle_lines(&mesh.triangles);
        let fast = to_bytes_with_triangles(&mesh.positions, 2, &lines);
        assert_eq!(fast, to_bytes(&mesh));
        assert_eq!(
            String::from_utf8(fast).unwrap(),
            "OFF\n3 2 0\n0 1.5 -2.25\n0.0000001 3 1000000000\n0.1 0.2 0.3\n3 0 1 2\n3 2 1 0\n"
        );
    }

    fn p() -> PathBuf {
        PathBuf::from("/scans/m.off")
    }

    const READER: Reader = Reader {
        parse,
        path: "/scans/m.off",
    };

    fn parse_str(s: &str) -> Result<Mesh> {
        parse(s.as_bytes(), &p(), &ReadOptions::default())
    }

    /// The error message of parsing `s`, checked to name the file.
    fn err(s: &str) -> String {
        READER.refuses(s.as_bytes(), &ReadOptions::default(), &[])
    }

    fn sample_mesh(colors: bool) -> Mesh {
        Mesh {
            positions: vec![
                [0.1, -0.2, 1e-7],
                [123456.789012345, 1.0 / 3.0, -0.0],
                [f64::MIN_POSITIVE, 1e300, -7.25],
                [2.0f64.sqrt(), std::f64::consts::PI, 42.0],
            ],
            triangles: vec![[0, 1, 2], [3, 2, 1], [0, 3, 1]],
            colors: colors.then(|| {
                vec![
                    [0.0, 1.0, 128.0 / 255.0],
                    [1.0 / 255.0, 254.0 / 255.0, 129.0 / 255.0],
                    [17.0 / 255.0, 34.0 / 255.0, 51.0 / 255.0],
                    [1.0, 1.0, 1.0],
                ]
            }),
        }
    }

    fn assert_bits_equal(a: &Mesh, b: &Mesh) {
        assert_eq!(a.positions.len(), b.positions.len());
        for (x, y) in a.positions.iter().zip(&b.positions) {
            for k in 0..3 {
                assert_eq!(x[k].to_bits(), y[k].to_bits());
            }
        }
        assert_eq!(a, b);
    }

    #[test]
    fn round_trip_off_and_coff_is_exact() {
        for colors in [false, true] {
            let m = sample_mesh(colors);
            let b = to_bytes(&m);
            assert!(b.starts_with(if colors { b"COFF\n" } else { b"OFF\n" }));
            let back = parse(&b, &p(), &ReadOptions::default()).unwrap();
            assert_bits_equal(&back, &m);
        }
    }

    #[test]
    fn comments_polygons_and_float_colours() {
        let s = "# made by hand\nCOFF # header\n\n5 2 0\n\
                 0 0 0 1 0 0 1\n1 0 0 0 1 0 1\n1 1 0 0 0 1 1\n0 1 0 0.5 0.5 0.5 1\n\
                 0.5 0.5 1 0 0 0 0 # apex\n\
                 4 0 1 2 3 255 0 0\n3 0 1 4\n";
        let m = parse_str(s).unwrap();
        assert_eq!(m.positions.len(), 5);
        // The quad is fanned around its first vertex.
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
        let c = m.colors.unwrap();
        assert_eq!(c[0], [1.0, 0.0, 0.0]);
        assert_eq!(c[3], [0.5, 0.5, 0.5]);
        // Counts on the header line; integer colours are 0-255.
        let m = parse_str("COFF 1 0 0\n1 2 3 255 0 51\n").unwrap();
        assert_eq!(m.colors.unwrap()[0], [1.0, 0.0, 51.0 / 255.0]);
    }

    #[test]
    fn bad_inputs_name_the_line() {
        let cases: &[(&str, &str)] = &[
            ("ply\n", "line 1"),
            ("OFF\n1 0\n0 0 0\n", "line 2"),
            ("OFF\n1 x 0\n0 0 0\n", "line 2"),
            ("OFF\n2 0 0\n0 0 0\n0 0            \n", "line 4"),
            ("OFF\n1 0 0\n0 nan 0\n", "line 3"),
            ("OFF\n1 0 0\n0 0 1e999\n", "line 3"),
            ("OFF\n1 0 0\n0 0 z\n", "line 3"),
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "line 6"),
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1    \n", "line 6"),
            ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n", "line 6"),
            (
                "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n",
                "line 7",
            ),
            (
                "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n# the end\n",
                "line 8",
            ),
            ("COFF\n1 0 0\n0 0 0 1 1    \n", "line 3"),
            ("NOFF\n1 0 0\n0 0 0\n", "line 3"),
            ("OFF BINARY\n\x00\x00", "line 1"),
            ("NNOFF\n1 0 0\n0 0 0\n", "line 1"),
            ("nOFF\n2\n1 0 0\n0 0\n", "line 2"),
            ("4OFF\n1 0 0\n0 0 0 0\n", "line 3"),
            (
                "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 0.5 0.5\n",
                "line 6",
            ),
        ];
        for (s, at) in cases {
            let e = err(s);
            assert!(e.contains(at), "{s:?}: {e}");
        }
        let e = err("");
        assert!(e.contains("whole file"), "{e}");
        let e = err("OFF\n");
        assert!(e.contains("line 2") && e.contains("end of file"), "{e}");
    }

    #[test]
    fn counts_beyond_limits_or_file_size_fail_before_allocating() {
        let e = err("OFF\n1000000 0 0\n0 0 0\n");
        assert!(e.contains("line 2") && e.contains("bytes"), "{e}");
        let e = err("OFF\n1 99999999999999999 0\n0 0 0\n");
        assert!(e.contains("line 2") && e.contains("max_triangles"), "{e}");
        let o = ReadOptions {
            max_vertices: 3,
            ..Default::default()
        };
        READER.refuses(
            &to_bytes(&sample_mesh(false)),
            &o,
            &["line 2", "max_vertices"],
        );
        // A pentagon makes 3 triangles: over a limit of 2 after triangulation.
        let o = ReadOptions {
            max_triangles: 2,
            ..Default::default()
        };
        let s = "OFF\n5 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 2 0\n5 0 1 2 3 4\n";
        READER.refuses(s.as_bytes(), &o, &["line 8", "triangulation"]);
    }

    #[test]
    fn binary_garbage_is_refused_at_its_byte() {
        READER.refuses_garbage((b"OFF\n1 0 0\n\x80\x81\n", 10), (b"OFF\n\x00", 4));
    }

    #[test]
    fn no_panic_on_arbitrary_prefixes() {
        READER.every_prefix(&to_bytes(&sample_mesh(true)));
    }
}
