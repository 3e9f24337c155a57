//! STL meshes (stereolithography), ASCII and binary.
//!
//! Binary: an 80-byte header, the facet count as a little-endian u32 at
//! byte 80, then 50 bytes per facet: the normal (3 × f32), three corners
//! (9 × f32) and a 2-byte attribute; the file is exactly 84 + 50 n bytes.
//! ASCII: `solid [name]`, then facets
//!
//! ```text
//! facet normal nx ny nz
//!   outer loop
//!     vertex x y z          three or more
//!   endloop
//! endfacet
//! ```
//!
//! and `endsolid [name]`; several solids one after the other are read as
//! one mesh. Keywords are case-insensitive, one statement per line. A file
//! is binary when its size is exactly 84 + 50 n for the count at byte 80,
//! otherwise ASCII when it begins with `solid`; anything else is refused
//! (a binary file whose size does not match its count is truncated or
//! corrupt).
//!
//! STL has no shared vertices: every facet repeats its corners. Corners are
//! merged into one vertex when their three coordinates are equal as numbers
//! (compared bit for bit as read, with -0 counted equal to +0): the vertex
//! keeps the first such corner's value, and vertices are numbered in the
//! order of their first corner in the file. Facets keep the file's order
//! and corner order (orientation). A facet with more than three corners
//! (ASCII) is fan-triangulated around its first; one with fewer is dropped
//! with a warning. Facet normals are checked (a non-finite one drops them
//! all, with a warning) but not kept: the stages compute their own.
//! Binary attribute bytes (some tools store a colour there) are ignored.

use super::text::{as_text, check_limit, parse_f64, snippet, TextLines};
use super::{ReadOptions, ReadReport, Warnings};
use crate::error::{Error, Location, Result};
use crate::mesh::Mesh;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::hash::{BuildHasherDefault, Hasher};
use std::path::Path;

/// Bytes of a binary facet.
const FACET_BYTES: u64 = 50;
/// Bytes before the first binary facet.
const HEADER_BYTES: u64 = 84;

/// Reads an STL file (ASCII or binary), merging equal corners.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    let bytes = super::text::read_file(path)?;
    parse(&bytes, path, opts)
}

/// Parses the bytes of an STL file; `path` is used in errors only.
pub fn parse(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    parse_with_report(bytes, path, opts).map(|(m, _)| m)
}

/// [`parse`], also saying what was read, merged and dropped.
pub fn parse_with_report(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    let count = binary_count(bytes);
    let exact = count.is_some_and(|n| HEADER_BYTES + FACET_BYTES * n as u64 == bytes.len() as u64);
    let solid = bytes
        .trim_ascii_start()
        .get(..5)
        .is_some_and(|b| b.eq_ignore_ascii_case(b"solid"));
    if !exact && solid {
        parse_ascii(bytes, path, opts, count)
    } else {
        parse_binary(bytes, path, opts)
    }
}

/// The facet count at byte 80 of a binary file.
fn binary_count(bytes: &[u8]) -> Option<u32> {
    let b = bytes.get(80..84)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// A fast, fixed hasher for the corner map (no need for SipHash's
/// resistance to chosen keys: the map is only looked up, never iterated).
#[derive(Default)]
struct CornerHasher(u64);

impl Hasher for CornerHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// Corners merged into vertices, numbered by first occurrence.
struct Merger {
    map: HashMap<[u64; 3], u32, BuildHasherDefault<CornerHasher>>,
    positions: Vec<[f64; 3]>,
    corners: u64,
    limit: usize,
}

impl Merger {
    fn new(capacity: usize, limit: usize) -> Self {
        Merger {
            map: HashMap::with_capacity_and_hasher(capacity, Default::default()),
            positions: Vec::with_capacity(capacity),
            corners: 0,
            limit,
        }
    }

    /// The vertex of corner `p` (found at `at`).
    fn vertex(&mut self, p: [f64; 3], path: &Path, at: impl Fn() -> Location) -> Result<u32> {
        self.corners += 1;
        // -0 and +0 are equal numbers: one key.
        let key = p.map(|c| if c == 0.0 { 0 } else { c.to_bits() });
        if let Some(&v) = self.map.get(&key) {
            return Ok(v);
        }
        if self.positions.len() >= self.limit {
            check_limit(
                path,
                at(),
                "distinct vertices",
                self.positions.len() as u64 + 1,
                self.limit,
                "max_vertices",
            )?;
        }
        let v = self.positions.len() as u32;
        self.positions.push(p);
        self.map.insert(key, v);
        Ok(v)
    }
}

fn parse_binary(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<(Mesh, ReadReport)> {
    let len = bytes.len() as u64;
    let Some(n) = binary_count(bytes) else {
        return Err(Error::format(
            path,
            Location::Byte(len),
            "a binary STL header (80 bytes and a facet count) or an ASCII STL beginning with `solid`",
            format!("{len} bytes"),
            "the file is empty, truncated or not STL",
        ));
    };
    let nf = check_limit(
        path,
        Location::Byte(80),
        "facets",
        n as u64,
        opts.max_triangles,
        "max_triangles",
    )?;
    let want = HEADER_BYTES + FACET_BYTES * n as u64;
    if len != want {
        let whole = (len.saturating_sub(HEADER_BYTES)) / FACET_BYTES;
        let (at, found, hint) = if len < want {
            (
                HEADER_BYTES + whole * FACET_BYTES,
                format!("{len} bytes, which hold {whole} whole facets"),
                "the file is truncated, or the count at byte 80 is wrong",
            )
        } else {
            (
                want,
                format!("{} more bytes", len - want),
                "the count at byte 80 is wrong, or this is not a binary STL",
            )
        };
        return Err(Error::format(
            path,
            Location::Byte(at),
            format!("{n} facets of 50 bytes after the 84-byte header, {want} bytes in all"),
            found,
            hint,
        ));
    }
    let max_v = opts.max_vertices.min(u32::MAX as usize);
    let mut merger = Merger::new(nf.saturating_mul(3).min(1 << 24) / 2, max_v);
    let mut triangles = Vec::with_capacity(nf);
    let mut warnings = Warnings::default();
    let mut attributes = 0u64;
    let f32_at =
        |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    for i in 0..nf {
        let base = HEADER_BYTES as usize + i * FACET_BYTES as usize;
        let normal = [f32_at(base), f32_at(base + 4), f32_at(base + 8)];
        if !normal.iter().all(|c| c.is_finite()) {
            warnings.add("normal", || {
                format!(
                    "byte {base}: the normal of facet {i} is ({}, {}, {}), not finite: the file's normals are dropped",
                    normal[0], normal[1], normal[2]
                )
            });
        }
        let mut t = [0u32; 3];
        for (k, v) in t.iter_mut().enumerate() {
            let o = base + 12 + 12 * k;
            let p = [f32_at(o), f32_at(o + 4), f32_at(o + 8)];
            if let Some(j) = p.iter().position(|c| !c.is_finite()) {
                return Err(Error::format(
                    path,
                    Location::Byte((o + 4 * j) as u64),
                    format!("a finite coordinate of corner {} of facet {i}", k + 1),
                    format!("{}", p[j]),
                    "NaN and infinite positions are not allowed; fix or remove the facet",
                ));
            }
            *v = merger.vertex(p.map(|c| c as f64), path, || Location::Byte(o as u64))?;
        }
        if bytes[base + 48] != 0 || bytes[base + 49] != 0 {
            attributes += 1;
        }
        triangles.push(t);
    }
    let mut report = ReadReport {
        variant: "STL binary".into(),
        file_vertices: merger.corners,
        file_faces: n as u64,
        merged_vertices: merger.corners - merger.positions.len() as u64,
        normals: (!warnings.has("normal") && n > 0).then(|| "per facet".to_string()),
        ..Default::default()
    };
    if attributes > 0 {
        report.ignored.push(format!(
            "the 2-byte facet attributes (non-zero in {attributes} facets; some tools keep a colour there)"
        ));
    }
    report.warnings = warnings.into_messages();
    Ok((Mesh::new(merger.positions, triangles), report))
}

/// The lower-case first word of a statement and the rest.
fn keyword(line: &str) -> (String, &str) {
    let line = line.trim();
    let (kw, rest) = match line.find(char::is_whitespace) {
        Some(i) => (&line[..i], line[i..].trim_start()),
        None => (line, ""),
    };
    (kw.to_ascii_lowercase(), rest)
}

/// Where an ASCII STL reader is in its grammar.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum State {
    /// Before `solid`.
    Start,
    /// In a solid, between facets.
    Solid,
    /// After `facet normal`, before `outer loop`.
    Facet,
    /// In `outer loop`.
    Loop,
    /// After `endloop`, before `endfacet`.
    EndLoop,
    /// After `endsolid`.
    Done,
}

impl State {
    fn expected(self) -> &'static str {
        match self {
            State::Start => "`solid [name]`",
            State::Solid => "`facet normal nx ny nz` or `endsolid`",
            State::Facet => "`outer loop`",
            State::Loop => "`vertex x y z` or `endloop`",
            State::EndLoop => "`endfacet`",
            State::Done => "`solid [name]` or the end of the file",
        }
    }
}

fn parse_ascii(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
    count: Option<u32>,
) -> Result<(Mesh, ReadReport)> {
    let text = as_text(bytes, path, "ASCII STL file").map_err(|e| match (e, count) {
        (Error::Format { at, found, .. }, Some(n)) => Error::format(
            path,
            at,
            format!(
                "an ASCII STL (the file begins with `solid`) or a binary STL of exactly 84 + 50 × {n} = {} bytes",
                HEADER_BYTES + FACET_BYTES * n as u64
            ),
            format!("{found}, in a file of {} bytes", bytes.len()),
            "the file is truncated or corrupt",
        ),
        (e, _) => e,
    })?;
    let max_v = opts.max_vertices.min(u32::MAX as usize);
    let mut stl = AsciiStl {
        path,
        opts,
        merger: Merger::new((text.len() / 150).min(1 << 24), max_v),
        triangles: Vec::with_capacity(text.len() / 250),
        warnings: Warnings::default(),
        corners: Vec::new(),
        facets: 0,
        polygons: 0,
        dropped: 0,
        facet_line: 0,
    };
    let mut state = State::Start;
    let mut lines = TextLines::new(text);
    for (n, l) in lines.by_ref() {
        if l.trim().is_empty() {
            continue;
        }
        let (kw, rest) = keyword(l);
        state = match (state, kw.as_str()) {
            (State::Start | State::Done, "solid") => State::Solid,
            (State::Solid, "endsolid") => State::Done,
            (State::Solid, "facet") => stl.facet(n, l, rest)?,
            (State::Facet, "outer") if keyword(rest).0 == "loop" => State::Loop,
            (State::Loop, "vertex") => stl.vertex(n, l, rest)?,
            (State::Loop, "endloop") => State::EndLoop,
            (State::EndLoop, "endfacet") => stl.end_facet(n)?,
            (s, _) => {
                return Err(Error::format(
                    path,
                    Location::Line(n),
                    s.expected(),
                    format!("`{}`", snippet(l)),
                    "the file is not a well-formed ASCII STL, or is truncated",
                ))
            }
        };
    }
    if state != State::Done {
        return Err(Error::format(
            path,
            Location::Line(lines.line_no() + 1),
            state.expected(),
            "end of file",
            if state == State::Start {
                "the file holds no solid"
            } else {
                "the file is truncated (every solid ends with `endsolid`)"
            },
        ));
    }
    let (merger, warnings) = (stl.merger, stl.warnings);
    let report = ReadReport {
        variant: "STL ascii".into(),
        file_vertices: merger.corners,
        file_faces: stl.facets,
        polygons: stl.polygons,
        dropped_faces: stl.dropped,
        merged_vertices: merger.corners - merger.positions.len() as u64,
        normals: (!warnings.has("normal") && stl.facets > 0).then(|| "per facet".to_string()),
        warnings: warnings.into_messages(),
        ..Default::default()
    };
    Ok((Mesh::new(merger.positions, stl.triangles), report))
}

/// An ASCII STL being read.
struct AsciiStl<'a> {
    path: &'a Path,
    opts: &'a ReadOptions,
    merger: Merger,
    triangles: Vec<[u32; 3]>,
    warnings: Warnings,
    /// The current facet's corners.
    corners: Vec<u32>,
    facets: u64,
    /// Facets of more than 3 corners.
    polygons: u64,
    /// Facets of fewer than 3 corners (dropped).
    dropped: u64,
    /// The line of the current facet.
    facet_line: usize,
}

impl AsciiStl<'_> {
    /// A `facet normal nx ny nz` line (`l`, line `n`; `rest` after `facet`).
    fn facet(&mut self, n: usize, l: &str, rest: &str) -> Result<State> {
        let (path, opts) = (self.path, self.opts);
        let (nk, nums) = keyword(rest);
        let t: Vec<&str> = nums.split_whitespace().collect();
        if nk != "normal" || t.len() != 3 {
            return Err(Error::format(
                path,
                Location::Line(n),
                "`facet normal nx ny nz`",
                format!("`{}`", snippet(l)),
                "the file is not a well-formed ASCII STL",
            ));
        }
        if !t.iter().all(|x| x.parse::<f64>().is_ok_and(f64::is_finite)) {
            self.warnings.add("normal", || {
                format!(
                    "line {n}: the facet normal `{}` is not three finite numbers: the file's normals are dropped",
                    snippet(nums)
                )
            });
        }
        self.facets += 1;
        if self.facets > opts.max_triangles as u64 {
            check_limit(
                path,
                Location::Line(n),
                "facets",
                self.facets,
                opts.max_triangles,
                "max_triangles",
            )?;
        }
        self.facet_line = n;
        self.corners.clear();
        Ok(State::Facet)
    }

    /// A `vertex x y z` line (`l`, line `n`; `rest` after `vertex`).
    fn vertex(&mut self, n: usize, l: &str, rest: &str) -> Result<State> {
        let path = self.path;
        let t: Vec<&str> = rest.split_whitespace().collect();
        if t.len() != 3 {
            return Err(Error::format(
                path,
                Location::Line(n),
                "`vertex x y z`",
                format!("{} values: `{}`", t.len(), snippet(l)),
                "fix or remove the line",
            ));
        }
        let p = [
            parse_f64(t[0], path, n, "x")?,
            parse_f64(t[1], path, n, "y")?,
            parse_f64(t[2], path, n, "z")?,
        ];
        self.corners
            .push(self.merger.vertex(p, path, || Location::Line(n))?);
        Ok(State::Loop)
    }

    /// The `endfacet` line `n`: the facet's triangles (a facet of fewer
    /// than 3 corners is dropped with a warning).
    fn end_facet(&mut self, n: usize) -> Result<State> {
        let (path, opts) = (self.path, self.opts);
        match self.corners.len() {
            0..=2 => {
                self.dropped += 1;
                let k = self.corners.len();
                let (line, facet) = (self.facet_line, self.facets - 1);
                self.warnings.add("short facet", || {
                    format!(
                        "line {line}: facet {facet} has {k} corners (a facet needs 3 or more): dropped"
                    )
                });
            }
            k => {
                if k > 3 {
                    self.polygons += 1;
                }
                let total = self.triangles.len() + k - 2;
                if total > opts.max_triangles {
                    check_limit(
                        path,
                        Location::Line(n),
                        "triangles after triangulation",
                        total as u64,
                        opts.max_triangles,
                        "max_triangles",
                    )?;
                }
                let c = &self.corners;
                for j in 1..k - 1 {
                    self.triangles.push([c[0], c[j], c[j + 1]]);
                }
            }
        }
        Ok(State::Solid)
    }
}

/// The unit normal of triangle `t` (zero when it has no area), as f32.
fn facet_normal(mesh: &Mesh, t: &[u32; 3]) -> [f32; 3] {
    let c = crate::mesh::tri_cross(&mesh.positions, t);
    let l = crate::mesh::norm(c);
    if l > 0.0 && l.is_finite() {
        c.map(|x| (x / l) as f32)
    } else {
        [0.0; 3]
    }
}

/// `mesh` as binary STL (positions rounded to f32; colours, unused vertices
/// and the vertex order are lost, which is why [`super::write_mesh`] does
/// not write STL). For tests, benchmarks and fuzzing seeds.
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(84 + 50 * mesh.triangles.len());
    let mut header = [b' '; 80];
    header[..20].copy_from_slice(b"facecorpus binary ST");
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in &mesh.triangles {
        for c in facet_normal(mesh, t) {
            out.extend_from_slice(&c.to_le_bytes());
        }
        for &v in t {
            for c in mesh.positions[v as usize] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

/// `mesh` as ASCII STL (positions in shortest round-trip form, so they read
/// back bit for bit; colours, unused vertices and the vertex order are
/// lost). For tests, benchmarks and fuzzing seeds.
pub fn to_ascii(mesh: &Mesh, name: &str) -> Vec<u8> {
    let mut s = String::with_capacity(64 + 200 * mesh.triangles.len());
    let _ = writeln!(s, "solid {name}");
    for t in &mesh.triangles {
        let n = facet_normal(mesh, t);
        let _ = writeln!(
            s,
            "  facet normal {} {} {}\n    outer loop",
            n[0], n[1], n[2]
        );
        for &v in t {
            let p = mesh.positions[v as usize];
            let _ = writeln!(s, "      vertex {} {} {}", p[0], p[1], p[2]);
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    let _ = writeln!(s, "endsolid {name}");
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn p() -> PathBuf {
        PathBuf::from("/scans/m.stl")
    }

    fn opts() -> ReadOptions {
        ReadOptions::default()
    }

    /// A square of two triangles sharing an edge, and a third triangle
    /// whose corner is -0 where the square's is +0.
    fn square() -> Mesh {
        Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.5, 0.5, 1.0],
            ],
            vec![[0, 1, 2], [0, 2, 3], [3, 2, 4]],
        )
    }

    #[test]
    fn binary_merges_equal_corners_in_first_occurrence_order() {
        let (m, r) = parse_with_report(&to_bytes(&square()), &p(), &opts()).unwrap();
        assert_eq!(m.positions, square().positions);
        assert_eq!(m.triangles, square().triangles);
        assert_eq!(r.variant, "STL binary");
        assert_eq!(
            (r.file_vertices, r.file_faces, r.merged_vertices),
            (9, 3, 4)
        );
        assert_eq!(r.normals.as_deref(), Some("per facet"));
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    }

    #[test]
    fn ascii_reads_exactly_and_merges_minus_zero() {
        let s = "solid sq\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n  endloop\n endfacet\n\
                 FACET NORMAL 0 0 1\n OUTER LOOP\n VERTEX -0 0 0\n VERTEX 1 1 0\n VERTEX 0.1 1 0\n ENDLOOP\n ENDFACET\nendsolid sq\n";
        let (m, r) = parse_with_report(s.as_bytes(), &p(), &opts()).unwrap();
        // -0 merged into the +0 written first, which it keeps.
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.positions[0][0].to_bits(), 0.0f64.to_bits());
        assert_eq!(m.positions[3], [0.1, 1.0, 0.0]);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(r.variant, "STL ascii");
        assert_eq!(r.merged_vertices, 2);
    }

    #[test]
    fn ascii_round_trip_is_bit_exact() {
        let mut m = square();
        m.positions[1] = [1.0 / 3.0, 1e-300, 123456.789012345];
        let back = parse(&to_ascii(&m, "x"), &p(), &opts()).unwrap();
        assert_eq!(back.positions, m.positions);
        assert_eq!(back.triangles, m.triangles);
    }

    #[test]
    fn binary_beginning_with_solid_is_read_as_binary() {
        let mut b = to_bytes(&square());
        b[..5].copy_from_slice(b"solid");
        assert_eq!(parse(&b, &p(), &opts()).unwrap().triangles.len(), 3);
    }
}
