//! Wavefront OBJ meshes, with per-vertex colours from `v x y z r g b` or
//! sampled from the material's `map_Kd` texture.
//!
//! The geometry (`v`, `vt`, `vn`, `f`) is parsed here, and the `.mtl`
//! material library through `tobj::load_mtl`. We do not take positions or
//! faces from `tobj::load_obj`: with `single_index: false` it still
//! renumbers the vertices of every model in the order the faces first use
//! them (dropping unused ones), starts a new model with its own numbering at
//! each `o`/`g` and `usemtl` change, and (without its `use_f64` feature,
//! which this crate does not enable) rounds positions to f32. This reader
//! instead returns one mesh whose vertex *i* is the file's *i*-th `v` line,
//! bit-exact, whatever the groups. Faces of any group are kept in file
//! order; polygons are fan-triangulated around their first corner (as tobj
//! does). Negative (relative) indices are supported. A line ending in a
//! backslash continues on the next (the OBJ specification's line
//! continuation). `#` starts a comment; `vp`, `l`, `p`, free-form geometry,
//! `g`, `o`, `s` and other statements are ignored.
//!
//! Colours: `v x y z r g b` (or `r g b a`, alpha dropped) on every `v` line
//! (0-1 floats, or 0-255 when some value exceeds 1) win. Otherwise, when
//! faces carry texture coordinates and their material (`usemtl`, from a
//! `mtllib` file next to the OBJ) has a `map_Kd` image (relative to the
//! `.mtl`), every face corner samples the image bilinearly at its UV (u
//! across, v up: row = (1 - v)(h - 1), column = u (w - 1); UVs outside
//! [0, 1] wrap) and a vertex gets the mean of its corners' samples;
//! vertices no textured corner touches get the mean colour of the others.
//!
//! Tolerated with a warning ([`parse_with_report`]): colours on only some
//! `v` lines, or not numbers in range, drop the vertex colours; a `vt` line
//! that is not one to three finite numbers, or a face's texture index that
//! is not an index of a `vt` line (including `v/vt` with no `vt` lines at
//! all), drops the texture coordinates (and so the texture colours); the
//! same for `vn` lines and normal indices (normals are never kept: the
//! stages compute their own); a missing `.mtl`, material or image leaves the
//! mesh without colours; a face with fewer than 3 corners is dropped (but a
//! file cut short in such a face, without a final newline, is refused as
//! truncated). Refused with an error naming the line: a `v` line that is
//! not 3, 4, 6 or 7 numbers, a non-finite position, a vertex index out of
//! range, a malformed face corner.

use super::text::{as_text, check_limit, divide_by_weight, read_file, snippet, TextLines};
use super::{ReadOptions, ReadReport, Warnings};
use crate::error::{Error, Location, Result};
use crate::mesh::Mesh;
use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Where the colours of a mesh read by [`read_with_color_source`] came from.
#[derive(Debug, Clone, PartialEq)]
pub enum ColorSource {
    /// `v x y z r g b` lines.
    VertexColors,
    /// Sampled from these texture images.
    Texture(Vec<PathBuf>),
    /// No colours, and why.
    None(String),
}

/// Reads an OBJ file: positions exactly as written in the order of the `v`
/// lines, triangles (polygons fan-triangulated), colours if any.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    read_with_color_source(path, opts).map(|(m, _)| m)
}

/// [`read`], also saying where the colours came from (or why there are none).
pub fn read_with_color_source(path: &Path, opts: &ReadOptions) -> Result<(Mesh, ColorSource)> {
    let bytes = read_file(path)?;
    parse_with_color_source(&bytes, path, opts)
}

/// Parses the bytes of an OBJ file. `path` names the file in errors, and its
/// folder is where `mtllib` files are looked for.
pub fn parse(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    parse_with_color_source(bytes, path, opts).map(|(m, _)| m)
}

/// [`parse`], also saying where the colours came from.
pub fn parse_with_color_source(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ColorSource)> {
    parse_all(bytes, path, opts).map(|(m, c, _)| (m, c))
}

/// [`parse`], also saying what was read, kept and dropped.
pub fn parse_with_report(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    parse_all(bytes, path, opts).map(|(m, _, r)| (m, r))
}

/// A face corner: vertex, texture coordinate (`NONE` if absent), material
/// slot (`NONE` if none).
#[derive(Clone, Copy)]
struct Corner {
    v: u32,
    vt: u32,
    mat: u32,
}

const NONE: u32 = u32::MAX;

/// The statement and the rest of a line, comments removed.
fn statement(line: &str) -> (&str, &str) {
    let line = match line.find('#') {
        Some(i) => &line[..i],
        None => line,
    }
    .trim();
    match line.find(char::is_whitespace) {
        Some(i) => (&line[..i], line[i..].trim()),
        None => (line, ""),
    }
}

/// The lines of an OBJ file with backslash continuations joined: each
/// item is the number of its first physical line and its text.
struct ObjLines<'a> {
    lines: TextLines<'a>,
}

impl<'a> ObjLines<'a> {
    fn new(text: &'a str) -> Self {
        ObjLines {
            lines: TextLines::new(text),
        }
    }

    /// True when nothing follows the line last returned.
    fn at_end(&self) -> bool {
        self.lines.bytes_left() == 0
    }
}

/// `l` without its continuation backslash, if it ends in one (comment
/// lines do not continue).
fn continued(l: &str) -> Option<&str> {
    let t = l.trim_end();
    (t.ends_with('\\') && !t.trim_start().starts_with('#')).then(|| &t[..t.len() - 1])
}

impl<'a> Iterator for ObjLines<'a> {
    type Item = (usize, Cow<'a, str>);
    fn next(&mut self) -> Option<(usize, Cow<'a, str>)> {
        let (n, l) = self.lines.next()?;
        let Some(head) = continued(l) else {
            return Some((n, Cow::Borrowed(l)));
        };
        let mut joined = head.to_string();
        for (_, next) in self.lines.by_ref() {
            joined.push(' ');
            match continued(next) {
                Some(part) => joined.push_str(part),
                None => {
                    joined.push_str(next);
                    break;
                }
            }
        }
        Some((n, Cow::Owned(joined)))
    }
}

/// Whether the `v` lines carry colours.
#[derive(Clone, Copy, PartialEq, Eq)]
enum VertexColours {
    /// No `v` line yet.
    Unknown,
    /// Every `v` line so far has a colour; the first `v` line.
    Yes(usize),
    /// No `v` line so far has one; the first `v` line.
    No(usize),
    /// Dropped (with a warning).
    Dropped,
}

/// Counts the statements `keys` in the file (continuations joined),
/// checking the vertex count against `max_v` on the way.
fn count_statements(text: &str, path: &Path, max_v: usize) -> Result<[usize; 3]> {
    let mut n = [0usize; 3];
    for (line, l) in ObjLines::new(text) {
        let k = match statement(&l).0 {
            "v" => 0,
            "vt" => 1,
            "vn" => 2,
            _ => continue,
        };
        n[k] = (n[k] + 1).min(u32::MAX as usize - 1);
        if k == 0 && n[0] > max_v {
            check_limit(
                path,
                Location::Line(line),
                "vertices",
                n[0] as u64,
                max_v,
                "max_vertices",
            )?;
        }
    }
    Ok(n)
}

fn parse_all(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ColorSource, ReadReport)> {
    let text = as_text(bytes, path, "Wavefront OBJ file")?;

    // Pass 1: how many `v`, `vt` and `vn` lines (checking the vertex limit).
    let max_v = opts.max_vertices.min(u32::MAX as usize - 1);
    let counts = count_statements(text, path, max_v)?;

    // Pass 2: parse.
    let mut obj = Obj::new(path, opts, counts);
    let mut lines = ObjLines::new(text);
    while let Some((n, line)) = lines.next() {
        let l: &str = &line;
        let (kw, rest) = statement(l);
        match kw {
            "v" => obj.vertex(n, l, rest)?,
            "vt" => obj.texcoord(n, rest),
            "vn" => obj.normal(n, rest),
            "usemtl" => obj.usemtl(rest),
            "mtllib" => {
                // The raw line: a file name may contain `#` or spaces.
                let raw = l.trim_start();
                let raw = raw.get(6..).unwrap_or_default().trim();
                if !raw.is_empty() {
                    obj.mtllibs.push(raw.to_string());
                }
            }
            "f" => {
                let cut_short = lines.at_end() && !text.ends_with('\n');
                obj.face(n, l, rest, cut_short)?;
            }
            "l" | "p" | "vp" | "curv" | "curv2" | "surf" => obj.ignore(kw),
            _ => {}
        }
    }
    Ok(obj.finish())
}

/// An OBJ file being read (pass 2).
struct Obj<'a> {
    path: &'a Path,
    opts: &'a ReadOptions,
    /// The `v`, `vt` and `vn` lines in the file.
    nv: usize,
    nvt: usize,
    nvn: usize,
    warnings: Warnings,
    positions: Vec<[f64; 3]>,
    vcolors: Vec<[f32; 3]>,
    vc: VertexColours,
    /// Some colour is above 1 (so all are 0-255).
    vc_over_one: bool,
    texcoords: Vec<[f64; 2]>,
    tex_ok: bool,
    tex_used: bool,
    n_normals: usize,
    normals_ok: bool,
    triangles: Vec<[u32; 3]>,
    /// The corners of the faces with texture coordinates.
    corners: Vec<Corner>,
    materials: Vec<String>,
    current_mat: u32,
    mtllibs: Vec<String>,
    /// The current face's corners.
    face: Vec<Corner>,
    faces: u64,
    polygons: u64,
    dropped: u64,
    ignored: Vec<(&'static str, u64)>,
}

impl<'a> Obj<'a> {
    fn new(path: &'a Path, opts: &'a ReadOptions, [nv, nvt, nvn]: [usize; 3]) -> Obj<'a> {
        Obj {
            path,
            opts,
            nv,
            nvt,
            nvn,
            warnings: Warnings::default(),
            positions: Vec::with_capacity(nv),
            vcolors: Vec::new(),
            vc: VertexColours::Unknown,
            vc_over_one: false,
            texcoords: Vec::with_capacity(nvt),
            tex_ok: true,
            tex_used: false,
            n_normals: 0,
            normals_ok: true,
            triangles: Vec::new(),
            corners: Vec::new(),
            materials: Vec::new(),
            current_mat: NONE,
            mtllibs: Vec::new(),
            face: Vec::new(),
            faces: 0,
            polygons: 0,
            dropped: 0,
            ignored: Vec::new(),
        }
    }

    /// A `v` line (`l`, line `n`, its values `rest`).
    fn vertex(&mut self, n: usize, l: &str, rest: &str) -> Result<()> {
        let path = self.path;
        let t: Vec<&str> = rest.split_whitespace().collect();
        if !matches!(t.len(), 3 | 4 | 6 | 7) {
            return Err(Error::format(
                path,
                Location::Line(n),
                "`v x y z`, `v x y z w` or `v x y z r g b [a]`",
                format!("{} values: `{}`", t.len(), snippet(l)),
                "fix or remove the line",
            ));
        }
        let mut p = [
            num(t[0], path, n, "x")?,
            num(t[1], path, n, "y")?,
            num(t[2], path, n, "z")?,
        ];
        if t.len() == 4 {
            let hint = "the position is divided by w; write `v x y z` instead";
            p = divide_by_weight(p, t[3], path, n, hint)?;
        }
        let i = self.positions.len();
        self.positions.push(p);
        self.vertex_colour(n, i, &t);
        Ok(())
    }

    /// The colour of vertex `i` (values `t` of its `v` line `n`), if the
    /// file's vertices have colours.
    fn vertex_colour(&mut self, n: usize, i: usize, t: &[&str]) {
        let colored = t.len() >= 6;
        let warnings = &mut self.warnings;
        self.vc = match self.vc {
            VertexColours::Unknown if colored => VertexColours::Yes(n),
            VertexColours::Unknown => VertexColours::No(n),
            VertexColours::Yes(first) if !colored => {
                warnings.add("colour", || format!("line {n}: vertex {i} has no colour, but the `v` line {first} and those after it have: the vertex colours are dropped"));
                VertexColours::Dropped
            }
            VertexColours::No(first) if colored => {
                warnings.add("colour", || format!("line {n}: vertex {i} has a colour, but the `v` line {first} and those after it have none: the vertex colours are dropped"));
                VertexColours::Dropped
            }
            v => v,
        };
        if colored && matches!(self.vc, VertexColours::Yes(_)) {
            let mut c = [0f32; 3];
            for k in 0..t.len() - 3 {
                let x = t[3 + k].parse::<f32>().ok().filter(|x| x.is_finite());
                match x {
                    Some(x) if (0.0..=255.0).contains(&x) => {
                        if k < 3 {
                            self.vc_over_one |= x > 1.0;
                            c[k] = x;
                        }
                    }
                    _ => {
                        warnings.add("colour", || format!(
                            "line {n}: the colour of vertex {i} has `{}`, not a number from 0 to 1 (or 0 to 255): the vertex colours are dropped",
                            snippet(t[3 + k])
                        ));
                        self.vc = VertexColours::Dropped;
                        break;
                    }
                }
            }
            self.vcolors.push(c);
        }
    }

    /// A `vt` line (line `n`, its values `rest`).
    fn texcoord(&mut self, n: usize, rest: &str) {
        let i = self.texcoords.len();
        let mut it = rest.split_whitespace();
        let (u, v, w, more) = (it.next(), it.next(), it.next(), it.next().is_some());
        let f = |s: Option<&str>| {
            s.map_or(Some(0.0), |s| {
                s.parse::<f64>().ok().filter(|x| x.is_finite())
            })
        };
        match (u.is_some() && !more, f(u), f(v), f(w)) {
            (true, Some(u), Some(v), Some(_)) => self.texcoords.push([u, v]),
            _ => {
                if self.tex_ok {
                    self.warnings.add("texture", || format!(
                        "line {n}: texture coordinate {} is `{}`, not `vt u [v [w]]` with finite numbers: the texture coordinates are dropped",
                        i + 1,
                        snippet(rest)
                    ));
                }
                self.tex_ok = false;
                self.texcoords.push([0.0, 0.0]);
            }
        }
    }

    /// A `vn` line (line `n`, its values `rest`).
    fn normal(&mut self, n: usize, rest: &str) {
        self.n_normals += 1;
        let ok = {
            let mut it = rest.split_whitespace();
            let v: Vec<Option<f64>> = it
                .by_ref()
                .take(3)
                .map(|s| s.parse::<f64>().ok().filter(|x| x.is_finite()))
                .collect();
            v.len() == 3 && v.iter().all(Option::is_some) && it.next().is_none()
        };
        if !ok && self.normals_ok {
            self.normals_ok = false;
            let k = self.n_normals;
            self.warnings.add("normal", || format!(
                "line {n}: normal {k} is `{}`, not `vn x y z` with finite numbers: the normals are dropped",
                snippet(rest)
            ));
        }
    }

    /// A `usemtl` line naming material `rest`.
    fn usemtl(&mut self, rest: &str) {
        self.current_mat = match self.materials.iter().position(|m| m == rest) {
            Some(i) => i as u32,
            None => {
                self.materials.push(rest.to_string());
                (self.materials.len() - 1) as u32
            }
        };
    }

    /// An `f` line (`l`, line `n`, its corners `rest`); `cut_short`: the
    /// file ends inside this line without a newline.
    fn face(&mut self, n: usize, l: &str, rest: &str, cut_short: bool) -> Result<()> {
        let (path, opts) = (self.path, self.opts);
        self.face.clear();
        for tok in rest.split_whitespace() {
            let refs = Refs {
                vs: (self.positions.len(), self.nv),
                vts: (self.texcoords.len(), self.nvt),
                vns: (self.n_normals, self.nvn),
            };
            let c = corner(
                tok,
                path,
                n,
                refs,
                self.current_mat,
                &mut self.warnings,
                &mut self.tex_ok,
                &mut self.normals_ok,
            )?;
            self.face.push(c);
        }
        self.faces += 1;
        let face = &self.face;
        if face.len() < 3 {
            if cut_short {
                return Err(Error::format(
                    path,
                    Location::Line(n),
                    "a face with at least 3 vertices",
                    format!("{} vertices: `{}`", face.len(), snippet(l)),
                    "the file ends in the middle of this line: it is truncated",
                ));
            }
            self.dropped += 1;
            let k = face.len();
            let faces = self.faces;
            self.warnings.add("short face", || {
                format!(
                    "line {n}: face {} has {k} vertices (a face needs 3 or more): dropped",
                    faces - 1
                )
            });
            return Ok(());
        }
        let total = self.triangles.len() + face.len() - 2;
        if total > opts.max_triangles {
            check_limit(
                path,
                Location::Line(n),
                "triangles",
                total as u64,
                opts.max_triangles,
                "max_triangles",
            )?;
        }
        if face.len() > 3 {
            self.polygons += 1;
        }
        for j in 1..face.len() - 1 {
            self.triangles.push([face[0].v, face[j].v, face[j + 1].v]);
        }
        if face.iter().any(|c| c.vt != NONE) {
            self.tex_used = true;
            self.corners.extend_from_slice(face);
        }
        Ok(())
    }

    /// A statement of kind `kw` that is counted and ignored.
    fn ignore(&mut self, kw: &str) {
        let key: &'static str = match kw {
            "l" => "lines (`l`)",
            "p" => "points (`p`)",
            "vp" => "parameter-space vertices (`vp`)",
            _ => "free-form curves and surfaces (`curv`, `curv2`, `surf`)",
        };
        match self.ignored.iter_mut().find(|(k, _)| *k == key) {
            Some(e) => e.1 += 1,
            None => self.ignored.push((key, 1)),
        }
    }

    /// The mesh, where its colours come from and the report.
    fn finish(self) -> (Mesh, ColorSource, ReadReport) {
        let mut warnings = self.warnings;
        let mut vcolors = self.vcolors;
        let (colors, source, problems) = if matches!(self.vc, VertexColours::Yes(_)) {
            if self.vc_over_one {
                for c in &mut vcolors {
                    for x in c.iter_mut() {
                        *x /= 255.0;
                    }
                }
            }
            (Some(vcolors), ColorSource::VertexColors, Vec::new())
        } else if !self.tex_ok {
            (
                None,
                ColorSource::None("the texture coordinates were dropped".into()),
                Vec::new(),
            )
        } else {
            texture_colors(
                self.path,
                &self.mtllibs,
                &self.materials,
                &self.corners,
                &self.texcoords,
                self.nv,
            )
        };
        for p in problems {
            warnings.add("material", || {
                format!("{p}: the mesh has no texture colours from it")
            });
        }
        let mut report = ReadReport {
            variant: "OBJ".into(),
            file_vertices: self.nv as u64,
            file_faces: self.faces,
            polygons: self.polygons,
            dropped_faces: self.dropped,
            colors: match &source {
                ColorSource::VertexColors => Some("per vertex (`v x y z r g b`)".into()),
                ColorSource::Texture(_) => {
                    Some("sampled from the texture at the face corners' `vt`".into())
                }
                ColorSource::None(_) => None,
            },
            normals: (self.n_normals > 0 && self.normals_ok)
                .then(|| "per face corner (`vn`)".to_string()),
            texture_coordinates: (self.tex_ok && self.tex_used)
                .then(|| "per face corner (`vt`)".to_string()),
            textures: match &source {
                ColorSource::Texture(t) => t.iter().map(|p| p.display().to_string()).collect(),
                _ => Vec::new(),
            },
            warnings: warnings.into_messages(),
            ..Default::default()
        };
        for (k, c) in self.ignored {
            report.ignored.push(format!("{c} {k}"));
        }
        (
            Mesh {
                positions: self.positions,
                triangles: self.triangles,
                colors,
            },
            source,
            report,
        )
    }
}

/// A finite number.
fn num(tok: &str, path: &Path, n: usize, what: &str) -> Result<f64> {
    super::text::parse_f64(tok, path, n, what)
}

/// What a face corner may refer to: (defined so far, defined in the whole
/// file) for the vertices, texture coordinates and normals.
#[derive(Clone, Copy)]
struct Refs {
    vs: (usize, usize),
    vts: (usize, usize),
    vns: (usize, usize),
}

/// Parses one face corner `v`, `v/vt`, `v//vn` or `v/vt/vn`. A bad vertex
/// index is an error; a bad texture or normal index drops the texture
/// coordinates or normals (clearing `tex_ok` or `normals_ok`, with a warning).
#[allow(clippy::too_many_arguments)]
fn corner(
    tok: &str,
    path: &Path,
    n: usize,
    refs: Refs,
    mat: u32,
    warnings: &mut Warnings,
    tex_ok: &mut bool,
    normals_ok: &mut bool,
) -> Result<Corner> {
    let mut parts = tok.split('/');
    let v = parts.next().unwrap_or_default();
    let vt = parts.next().unwrap_or_default();
    let vn = parts.next().unwrap_or_default();
    if v.is_empty() || parts.next().is_some() {
        return Err(Error::format(
            path,
            Location::Line(n),
            "a face corner `v`, `v/vt`, `v//vn` or `v/vt/vn`",
            format!("`{}`", snippet(tok)),
            "fix the face",
        ));
    }
    let v = index(v, path, n, refs.vs, "vertex")?;
    let mut vti = NONE;
    if !vt.is_empty() && *tex_ok {
        match index(vt, path, n, refs.vts, "texture coordinate") {
            Ok(i) => vti = i,
            Err(e) => {
                *tex_ok = false;
                let why = if refs.vts.1 == 0 {
                    format!("the corner `{}` refers to a texture coordinate, but the file has no `vt` lines", snippet(tok))
                } else {
                    error_detail(&e)
                };
                warnings.add("texture", || {
                    format!("line {n}: {why}: the texture coordinates are dropped")
                });
            }
        }
    }
    if !vn.is_empty() && *normals_ok {
        if let Err(e) = index(vn, path, n, refs.vns, "normal") {
            *normals_ok = false;
            let why = if refs.vns.1 == 0 {
                format!(
                    "the corner `{}` refers to a normal, but the file has no `vn` lines",
                    snippet(tok)
                )
            } else {
                error_detail(&e)
            };
            warnings.add("normal", || {
                format!("line {n}: {why}: the normals are dropped")
            });
        }
    }
    Ok(Corner { v, vt: vti, mat })
}

/// "expected ..., found ..." of a format error, for a warning.
fn error_detail(e: &Error) -> String {
    match e {
        Error::Format {
            expected, found, ..
        } => format!("expected {expected}, found {found}"),
        e => e.to_string(),
    }
}

/// A 1-based (or negative, relative) OBJ index as a 0-based one.
fn index(
    tok: &str,
    path: &Path,
    n: usize,
    (so_far, total): (usize, usize),
    what: &str,
) -> Result<u32> {
    let bad = |expected: String| {
        Error::format(
            path,
            Location::Line(n),
            expected,
            format!("{what} index `{}`", snippet(tok)),
            "the face refers to an element that does not exist",
        )
    };
    let x: i64 = tok
        .parse()
        .map_err(|_| bad(format!("an integer {what} index")))?;
    let i = if x > 0 {
        x - 1
    } else if x < 0 {
        so_far as i64 + x
    } else {
        -1
    };
    if i < 0 || i as u64 >= total as u64 {
        let range = if x < 0 {
            format!("a relative {what} index from -1 to -{so_far} (the {what}s defined so far)")
        } else {
            format!("a {what} index from 1 to {total}")
        };
        return Err(bad(range));
    }
    Ok(i as u32)
}

/// Colours sampled from the texture of each corner's material, and the
/// problems met (a missing library, material or image).
fn texture_colors(
    path: &Path,
    mtllibs: &[String],
    materials: &[String],
    corners: &[Corner],
    texcoords: &[[f64; 2]],
    nv: usize,
) -> (Option<Vec<[f32; 3]>>, ColorSource, Vec<String>) {
    let none = |why: String| (None, ColorSource::None(why), Vec::new());
    if corners.is_empty() {
        return none("no face has texture coordinates".into());
    }
    if mtllibs.is_empty() {
        return none("the file names no material library (mtllib)".into());
    }
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut problems: Vec<String> = Vec::new();
    let textures = material_textures(dir, mtllibs, &mut problems);
    // Faces without `usemtl` use the library's only textured material, if
    // there is exactly one.
    let fallback = if textures.len() == 1 {
        textures.values().next().cloned()
    } else {
        None
    };
    let slot_texture: Vec<Option<PathBuf>> =
        materials.iter().map(|m| textures.get(m).cloned()).collect();

    let mut images: HashMap<PathBuf, Option<image::RgbImage>> = HashMap::new();
    let mut sums = vec![[0f64; 3]; nv];
    let mut counts = vec![0u32; nv];
    for c in corners {
        if c.vt == NONE {
            continue;
        }
        let tex = if c.mat == NONE {
            fallback.as_ref()
        } else {
            slot_texture.get(c.mat as usize).and_then(|t| t.as_ref())
        };
        let Some(tex) = tex else { continue };
        let img = images
            .entry(tex.clone())
            .or_insert_with(|| match image::open(tex) {
                Ok(i) => {
                    let i = i.to_rgb8();
                    (i.width() > 0 && i.height() > 0).then_some(i)
                }
                Err(e) => {
                    problems.push(format!("texture {} could not be read: {e}", tex.display()));
                    None
                }
            });
        let (Some(img), Some(uv)) = (img.as_ref(), texcoords.get(c.vt as usize)) else {
            continue;
        };
        let (Some(s), Some(k)) = (sums.get_mut(c.v as usize), counts.get_mut(c.v as usize)) else {
            continue;
        };
        let rgb = sample_bilinear(img, uv[0], uv[1]);
        for j in 0..3 {
            s[j] += rgb[j];
        }
        *k += 1;
    }
    let sampled = counts.iter().filter(|&&k| k > 0).count();
    if sampled == 0 {
        let why = if problems.is_empty() {
            "no face's material has a usable map_Kd texture".to_string()
        } else {
            problems.join("; ")
        };
        return (None, ColorSource::None(why), problems);
    }
    let mut mean = [0f64; 3];
    let mut colors: Vec<[f32; 3]> = Vec::with_capacity(nv);
    for (s, &k) in sums.iter().zip(&counts) {
        if k > 0 {
            let c = [s[0] / k as f64, s[1] / k as f64, s[2] / k as f64];
            for j in 0..3 {
                mean[j] += c[j] / sampled as f64;
            }
            colors.push([c[0] as f32, c[1] as f32, c[2] as f32]);
        } else {
            colors.push([f32::NAN; 3]);
        }
    }
    let mean = [mean[0] as f32, mean[1] as f32, mean[2] as f32];
    for c in &mut colors {
        if c[0].is_nan() {
            *c = mean;
        }
    }
    let mut used: Vec<PathBuf> = images
        .into_iter()
        .filter_map(|(p, i)| i.map(|_| p))
        .collect();
    used.sort();
    (Some(colors), ColorSource::Texture(used), problems)
}

/// Material name -> texture file (`map_Kd`), over all the libraries
/// `mtllibs` under `dir` (later ones win, as in tobj); a missing library
/// or texture, or one that does not read, is added to `problems`.
fn material_textures(
    dir: &Path,
    mtllibs: &[String],
    problems: &mut Vec<String>,
) -> HashMap<String, PathBuf> {
    let mut textures: HashMap<String, PathBuf> = HashMap::new();
    for lib in mtllibs {
        let Some(file) = existing(dir, lib) else {
            problems.push(format!(
                "material library {} not found",
                dir.join(lib).display()
            ));
            continue;
        };
        let mtl_dir = file.parent().unwrap_or(Path::new("")).to_path_buf();
        match tobj::load_mtl(&file) {
            Ok((mats, _)) => {
                for m in mats {
                    if let Some(tex) = m.diffuse_texture.as_deref() {
                        match existing(&mtl_dir, tex) {
                            Some(t) => {
                                textures.insert(m.name.clone(), t);
                            }
                            None => problems.push(format!(
                                "texture {} of material `{}` not found",
                                mtl_dir.join(tex).display(),
                                m.name
                            )),
                        }
                    }
                }
            }
            Err(e) => problems.push(format!("{}: {e}", file.display())),
        }
    }
    textures
}

/// `dir/name` if it exists; else, for names with options or spaces, the
/// last whitespace-separated word of `name` under `dir`.
fn existing(dir: &Path, name: &str) -> Option<PathBuf> {
    let p = dir.join(name);
    if p.is_file() {
        return Some(p);
    }
    let last = name.split_whitespace().last()?;
    let p = dir.join(last);
    p.is_file().then_some(p)
}

/// The colour (in [0, 1]) of `img` at texture coordinate (u, v), bilinear;
/// v = 1 is the top row. Coordinates outside [0, 1] wrap around.
fn sample_bilinear(img: &image::RgbImage, u: f64, v: f64) -> [f64; 3] {
    let wrap = |t: f64| {
        if !t.is_finite() {
            0.0
        } else if (0.0..=1.0).contains(&t) {
            t
        } else {
            t.rem_euclid(1.0)
        }
    };
    let (w, h) = img.dimensions();
    let x = wrap(u) * (w.saturating_sub(1)) as f64;
    let y = (1.0 - wrap(v)) * (h.saturating_sub(1)) as f64;
    let x0 = (x.floor() as u32).min(w - 1);
    let y0 = (y.floor() as u32).min(h - 1);
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let fx = x - x0 as f64;
    let fy = y - y0 as f64;
    let px = |x: u32, y: u32| img.get_pixel(x, y).0;
    let (a, b, c, d) = (px(x0, y0), px(x1, y0), px(x0, y1), px(x1, y1));
    let mut out = [0f64; 3];
    for k in 0..3 {
        let top = a[k] as f64 * (1.0 - fx) + b[k] as f64 * fx;
        let bottom = c[k] as f64 * (1.0 - fx) + d[k] as f64 * fx;
        out[k] = (top * (1.0 - fy) + bottom * fy) / 255.0;
    }
    out
}

/// Writes `mesh` as OBJ: `v x y z` (or `v x y z r g b` with colours in
/// [0, 1]) and `f i j k` with 1-based indices. Positions and colours use
/// shortest round-trip formatting, so both read back bit for bit.
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    let mut s = String::with_capacity(40 * mesh.positions.len() + 24 * mesh.triangles.len() + 32);
    s.push_str("# facecorpus OBJ export\n");
    for (i, p) in mesh.positions.iter().enumerate() {
        let _ = write!(s, "v {} {} {}", p[0], p[1], p[2]);
        if let Some(colors) = &mesh.colors {
            let c = colors.get(i).copied().unwrap_or([0.0; 3]);
            let f = |x: f32| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
            let _ = write!(s, " {} {} {}", f(c[0]), f(c[1]), f(c[2]));
        }
        s.push('\n');
    }
    for t in &mesh.triangles {
        let _ = writeln!(
            s,
            "f {} {} {}",
            t[0] as u64 + 1,
            t[1] as u64 + 1,
            t[2] as u64 + 1
        );
    }
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_support::Reader;

    fn samples() -> PathBuf {
        let dir = std::env::var("FACECORPUS_SAMPLES")
            .map(PathBuf::from)
            .unwrap_or_else(|_| {
                PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"))
            });
        assert!(
            dir.is_dir(),
            "sample data not found at {} (set FACECORPUS_SAMPLES to the shared data folder)",
            dir.display()
        );
        dir
    }

    fn sample(rel: &str) -> PathBuf {
        let p = samples().join(rel);
        assert!(p.is_file(), "sample file {} is missing", p.display());
        p
    }

    /// A fresh scratch folder for one test.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("facecorpus-obj-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("cannot create a scratch folder");
        d
    }

    fn p() -> PathBuf {
        PathBuf::from("/scans/m.obj")
    }

    const READER: Reader = Reader {
        parse,
        path: "/scans/m.obj",
    };

    fn parse_str(s: &str) -> Result<Mesh> {
        parse(s.as_bytes(), &p(), &ReadOptions::default())
    }

    /// The error message of parsing `s`, checked to name the file.
    fn err(s: &str) -> String {
        READER.refuses(s.as_bytes(), &ReadOptions::default(), &[])
    }

    /// The `v` lines of an OBJ file, parsed by hand.
    fn hand_parse_v(path: &Path) -> Vec<[f64; 3]> {
        let text = std::fs::read_to_string(path).unwrap();
        text.lines()
            .filter(|l| l.starts_with("v "))
            .map(|l| {
                let t: Vec<f64> = l[2..]
                    .split_whitespace()
                    .take(3)
                    .map(|x| x.parse().unwrap())
                    .collect();
                [t[0], t[1], t[2]]
            })
            .collect()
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
                    [0.0, 1.0, 0.1],
                    [1.0 / 3.0, 0.999_999_9, 1e-8],
                    [0.5, 0.25, 0.125],
                    [1.0, 1.0, 1.0],
                ]
            }),
        }
    }

    #[test]
    fn round_trip_is_exact_with_and_without_colours() {
        for colors in [false, true] {
            let m = sample_mesh(colors);
            let back = parse(&to_bytes(&m), &p(), &ReadOptions::default()).unwrap();
            for (a, b) in back.positions.iter().zip(&m.positions) {
                for k in 0..3 {
                    assert_eq!(a[k].to_bits(), b[k].to_bits());
                }
            }
            assert_eq!(back, m);
        }
    }

    #[test]
    fn template_keeps_the_v_line_order() {
        let path = sample("meshmonk/Template.obj");
        let (m, src) = read_with_color_source(&path, &ReadOptions::default()).unwrap();
        assert_eq!(m.n_vertices(), 7160);
        assert_eq!(m.n_triangles(), 14050);
        assert_eq!(m.positions, hand_parse_v(&path));
        // Template.mtl does not exist: no colours, not an error.
        assert!(m.colors.is_none());
        assert!(
            matches!(src, ColorSource::None(ref why) if why.contains("Template.mtl")),
            "{src:?}"
        );
        m.validate("Template").unwrap();
    }

    #[test]
    fn demo_face_and_simpop_read() {
        let m = read(
            &sample("meshmonk/DemoFace_10K.obj"),
            &ReadOptions::default(),
        )
        .unwrap();
        assert_eq!(m.n_vertices(), 10000);
        assert_eq!(m.n_triangles(), 18324);
        let s = read(
            &sample("meshmonk/simulated/SIMPOP_01.obj"),
            &ReadOptions::default(),
        )
        .unwrap();
        let t = read(&sample("meshmonk/Template.obj"), &ReadOptions::default()).unwrap();
        // Same topology as the template.
        assert_eq!(s.triangles, t.triangles);
    }

    #[test]
    fn james_keeps_order_and_is_coloured_from_its_texture() {
        let path = sample("menpo3d/james.obj");
        let (m, src) = read_with_color_source(&path, &ReadOptions::default()).unwrap();
        assert_eq!(m.n_vertices(), 6393);
        assert_eq!(m.n_triangles(), 12228);
        assert_eq!(m.positions, hand_parse_v(&path));
        // First face: `f 2261/1 4093/2 926/3`.
        assert_eq!(m.triangles[0], [2260, 4092, 925]);
        assert!(
            matches!(src, ColorSource::Texture(ref t) if t[0].ends_with("james.jpg")),
            "{src:?}"
        );
        let c = m.colors.as_ref().expect("james.obj must come out coloured");
        assert_eq!(c.len(), 6393);
        assert!(c.iter().all(|x| x.iter().all(|v| (0.0..=1.0).contains(v))));
        assert!(c.iter().any(|x| *x != c[0]), "all colours equal");
        let mean: Vec<f64> = (0..3)
            .map(|k| c.iter().map(|x| x[k] as f64).sum::<f64>() / c.len() as f64)
            .collect();
        assert!(mean[0] > mean[2], "not a skin tone on average: {mean:?}");
        m.validate("james").unwrap();
    }

    /// Documents why we do not take geometry from `tobj::load_obj`: it
    /// renumbers vertices in first-use order (and rounds to f32 here).
    #[test]
    fn tobj_renumbers_vertices_but_agrees_on_faces() {
        for rel in [
            "menpo3d/james.obj",
            "meshmonk/Template.obj",
            "meshmonk/DemoFace_10K.obj",
        ] {
            let path = sample(rel);
            let ours = read(&path, &ReadOptions::default()).unwrap();
            let opts = tobj::LoadOptions {
                single_index: false,
                triangulate: true,
                ..Default::default()
            };
            let (models, _) = tobj::load_obj(&path, &opts).unwrap();
            assert_eq!(models.len(), 1, "{rel}");
            let tm = &models[0].mesh;
            let tpos = |i: u32| {
                let i = i as usize * 3;
                [tm.positions[i], tm.positions[i + 1], tm.positions[i + 2]]
            };
            let f32s = |p: [f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
            // tobj's vertex 0 is the first vertex of the first face, not `v` line 1.
            let first = ours.triangles[0][0] as usize;
            assert_eq!(tpos(0), f32s(ours.positions[first]), "{rel}");
            if rel.contains("james") {
                assert_ne!(tpos(0), f32s(ours.positions[0]));
            }
            // Same triangles in the same order, up to the renumbering.
            assert_eq!(tm.indices.len(), 3 * ours.triangles.len(), "{rel}");
            for (t, tt) in ours.triangles.iter().zip(tm.indices.chunks(3)) {
                for k in 0..3 {
                    assert_eq!(tpos(tt[k]), f32s(ours.positions[t[k] as usize]), "{rel}");
                }
            }
        }
    }

    #[test]
    fn groups_keep_the_global_vertex_order() {
        let s = "o a\nv 0 0 0\nv 1 0 0\ng b\nv 0 1 0\nv 1 1 0\nusemtl x\nf 4 3 2\ng a\nf -4 -3 -2\nf 1 2 3 4\n";
        let m = parse_str(s).unwrap();
        assert_eq!(m.positions[3], [1.0, 1.0, 0.0]);
        assert_eq!(
            m.triangles,
            vec![[3, 2, 1], [0, 1, 2], [0, 1, 2], [0, 2, 3]]
        );
    }

    #[test]
    fn vertex_colours_and_weights() {
        let m = parse_str("v 1 2 3 0.5 0.25 1\nv 2 4 6 1 0 0\nf 1 2 1\n").unwrap();
        assert_eq!(m.colors.unwrap(), vec![[0.5, 0.25, 1.0], [1.0, 0.0, 0.0]]);
        let m = parse_str("v 1 2 3 255 0 51\nf 1 1 1\n").unwrap();
        assert_eq!(m.colors.unwrap(), vec![[1.0, 0.0, 51.0 / 255.0]]);
        let m = parse_str("v 2 4 6 2\n").unwrap();
        assert_eq!(m.positions, vec![[1.0, 2.0, 3.0]]);
        assert!(m.colors.is_none());
    }

    #[test]
    fn bad_inputs_name_the_line() {
        let cases: &[(&str, &str)] = &[
            ("v 0 0\n", "line 1"),
            ("v 0 0 0\nv 0 x 0\n", "line 2"),
            ("v 0 0 0\nv 0 nan 0\n", "line 2"),
            ("v 0 0 0\nv 0 0 inf\n", "line 2"),
            ("v 0 0 0 0\n", "line 1"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "line 4"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "line 4"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "line 4"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/1/1/1\n", "line 4"),
            ("v 0 0 0 1 1\n", "line 1"),
            // Cut short in a face, without a final newline: truncated.
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2", "line 4"),
        ];
        for (s, at) in cases {
            let e = err(s);
            assert!(e.contains(at), "{s:?}: {e}");
        }
    }

    #[test]
    fn limits_are_checked() {
        let s = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n";
        READER.over_limits(s.as_bytes(), (3, "line 4"), (1, "line 5", "max_triangles"));
    }

    #[test]
    fn binary_garbage_is_refused_at_its_byte() {
        READER.refuses_garbage((b"v 0 0 0\n\xc3\x28", 8), (b"v 0 0 0\x00\n", 7));
    }

    #[test]
    fn texture_is_sampled_bilinearly_with_v_flipped() {
        let dir = scratch("tex");
        // 3 x 2 image: top row red, black, white; bottom row blue, black, white.
        let img = image::RgbImage::from_raw(
            3,
            2,
            vec![
                255, 0, 0, 0, 0, 0, 255, 255, 255, //
                0, 0, 255, 0, 0, 0, 255, 255, 255,
            ],
        )
        .unwrap();
        img.save(dir.join("skin.png")).unwrap();
        std::fs::create_dir_all(dir.join("mat")).unwrap();
        std::fs::write(
            dir.join("mat/face.mtl"),
            "newmtl skin\nKd 1 1 1\nmap_Kd ../skin.png\n",
        )
        .unwrap();
        let obj = "mtllib mat/face.mtl\n\
                   v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 5 5 5\n\
                   vt 0 1\nvt 0 0\nvt 0.75 0.5\nvt 1 1\nvt 0 0.5\n\
                   usemtl skin\n\
                   f 1/1 2/2 3/3\nf 4/4 3/5 2/3\n";
        std::fs::write(dir.join("face.obj"), obj).unwrap();
        let (m, src) =
            read_with_color_source(&dir.join("face.obj"), &ReadOptions::default()).unwrap();
        assert!(
            matches!(src, ColorSource::Texture(ref t) if t[0].ends_with("skin.png")),
            "{src:?}"
        );
        let c = m.colors.unwrap();
        let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6);
        // (0, 1): top-left, red. (0, 0): bottom-left, blue.
        assert!(close(c[0], [1.0, 0.0, 0.0]), "{:?}", c[0]);
        // Vertex 2 (index 1): corners (0,0) blue and (0.75,0.5): x=1.5, y=0.5 ->
        // mean of black and white rows = 0.5 grey; averaged with blue.
        let grey = sample_bilinear(&img, 0.75, 0.5);
        assert!(
            (grey[0] - 0.5).abs() < 1e-12 && (grey[2] - 0.5).abs() < 1e-12,
            "{grey:?}"
        );
        let want = [(0.0 + 0.5) / 2.0, (0.0 + 0.5) / 2.0, (1.0 + 0.5) / 2.0];
        assert!(close(c[1], want), "{:?}", c[1]);
        // Vertex 3: corners (0.75,0.5) and (0,0.5): red/blue mix = (0.5,0,0.5).
        let want = [(0.5 + 0.5) / 2.0, (0.5 + 0.0) / 2.0, (0.5 + 0.5) / 2.0];
        assert!(close(c[2], want), "{:?}", c[2]);
        // Vertex 4: (1, 1): top-right, white.
        assert!(close(c[3], [1.0, 1.0, 1.0]), "{:?}", c[3]);
        // Vertex 5 is in no face: the mean of the others.
        let mean: Vec<f32> = (0..3)
            .map(|k| (c[0][k] + c[1][k] + c[2][k] + c[3][k]) / 4.0)
            .collect();
        assert!(close(c[4], [mean[0], mean[1], mean[2]]), "{:?}", c[4]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn missing_material_or_texture_is_not_an_error() {
        let dir = scratch("missing");
        let obj =
            "mtllib nothere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl a\nf 1/1 2/1 3/1\n";
        std::fs::write(dir.join("a.obj"), obj).unwrap();
        let (m, src) = read_with_color_source(&dir.join("a.obj"), &ReadOptions::default()).unwrap();
        assert!(m.colors.is_none());
        assert!(
            matches!(src, ColorSource::None(ref w) if w.contains("nothere.mtl")),
            "{src:?}"
        );
        std::fs::write(dir.join("nothere.mtl"), "newmtl a\nmap_Kd gone.jpg\n").unwrap();
        let (m, src) = read_with_color_source(&dir.join("a.obj"), &ReadOptions::default()).unwrap();
        assert!(m.colors.is_none());
        assert!(
            matches!(src, ColorSource::None(ref w) if w.contains("gone.jpg")),
            "{src:?}"
        );
        // A texture that is not an image.
        std::fs::write(dir.join("gone.jpg"), "not a jpeg").unwrap();
        let (m, src) = read_with_color_source(&dir.join("a.obj"), &ReadOptions::default()).unwrap();
        assert!(m.colors.is_none());
        assert!(
            matches!(src, ColorSource::None(ref w) if w.contains("gone.jpg")),
            "{src:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn no_panic_on_arbitrary_prefixes() {
        READER.every_prefix(&to_bytes(&sample_mesh(true)));
    }
}
