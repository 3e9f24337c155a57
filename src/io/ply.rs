//! PLY meshes (Stanford polygon files): ASCII, binary little- and big-endian.
//!
//! The header (`ply`, `format ascii 1.0`, `format binary_little_endian
//! 1.0` or `format binary_big_endian 1.0`, `comment`/`obj_info` lines,
//! `element` and `property` declarations, `end_header`) is parsed strictly.
//! Any element and property layout is read; what the mesh needs is found by
//! name, every other property and element is skipped according to its type
//! (lists included):
//!
//! - the `vertex` element (required) has scalar `x`, `y`, `z` of any type;
//!   optional colours `red`, `green`, `blue` (or `diffuse_red` ...;
//!   integer colours are 0-255, float colours 0-1; `alpha` is skipped),
//!   normals `nx`, `ny`, `nz`, texture coordinates `u`/`v`, `s`/`t` or
//!   `texture_u`/`texture_v`;
//! - the optional `face` element has an integer list `vertex_indices` (or
//!   `vertex_index`), and may carry more lists (MeshLab's `property list
//!   uchar float texcoord` after the indices) and scalars; faces with more
//!   than 3 vertices are fan-triangulated around their first vertex;
//! - without a `face` element, a `tristrips` element (an integer list
//!   `vertex_indices`, strips separated by -1) gives the triangles;
//! - `comment TextureFile <image>` names a texture (reported, not sampled).
//!
//! In ASCII files each element instance is one line with exactly its
//! values; in binary files nothing may follow the last element. Normals and
//! texture coordinates are checked but not kept (the stages compute their
//! own normals). Tolerated with a warning ([`parse_with_report`]): a
//! colour that is not a number in range, or only some of the three
//! channels, drops the colours; a non-finite normal the normals; a face
//! with fewer than 3 vertices is dropped. Refused with an error naming the
//! header or ASCII line, or the byte offset in binary data: a malformed
//! header, no `x`/`y`/`z`, a non-finite position, an index out of range, a
//! body shorter or longer than the header says. Counts are checked against
//! the [`ReadOptions`] limits and the body size before allocating.

use super::bjut::{as_text, check_limit, next_nonblank, snippet, to_u8, TextLines};
use super::{ReadOptions, ReadReport, Warnings};
use crate::error::{Error, Location, Result};
use crate::mesh::Mesh;
use std::path::Path;

/// Reads a PLY file (ASCII or binary), keeping the file's vertex order and
/// exact positions.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    let bytes = super::bjut::read_file(path)?;
    parse(&bytes, path, opts)
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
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
    fn from_name(s: &str) -> Option<Scalar> {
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

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_int(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The range of an integer type.
    fn int_range(self) -> (i64, i64) {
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
enum Kind {
    Scalar(Scalar),
    List(Scalar, Scalar),
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
    line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

impl Encoding {
    fn name(self) -> &'static str {
        match self {
            Encoding::Ascii => "PLY ascii",
            Encoding::BinaryLe => "PLY binary little-endian",
            Encoding::BinaryBe => "PLY binary big-endian",
        }
    }
}

/// A value read from the body.
#[derive(Debug, Clone, Copy)]
enum Num {
    I(i64),
    F(f64),
}

impl Num {
    fn as_f64(self) -> f64 {
        match self {
            Num::I(i) => i as f64,
            Num::F(f) => f,
        }
    }
}

/// Parses the bytes of a PLY file; `path` is used in errors only.
pub fn parse(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    parse_with_report(bytes, path, opts).map(|(m, _)| m)
}

/// The names of the properties of `e`, for messages.
fn names(e: &Element) -> String {
    e.props
        .iter()
        .map(|p| p.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The first of `names` that `e` has as a scalar property.
fn scalar(e: &Element, names: &[&str]) -> Option<usize> {
    names.iter().find_map(|n| {
        e.props
            .iter()
            .position(|p| p.name == *n && matches!(p.kind, Kind::Scalar(_)))
    })
}

/// Three scalar properties by name: all of them, or why not (None: none).
fn triple(e: &Element, sets: &[[&str; 3]]) -> std::result::Result<Option<[usize; 3]>, String> {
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

/// What a property of the vertex element is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Skip,
    Position(usize),
    Colour(usize),
    Normal,
}

/// [`parse`], also saying what was read and dropped.
pub fn parse_with_report(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    let header = parse_header(bytes, path)?;
    let (encoding, elements, body_start, header_lines) = (
        header.encoding,
        header.elements,
        header.body_start,
        header.lines,
    );
    let body_len = (bytes.len() - body_start) as u64;
    let mut warnings = Warnings::default();
    let mut report = ReadReport {
        variant: encoding.name().into(),
        textures: header.textures,
        ..Default::default()
    };

    // Roles of the elements and their properties.
    for (i, e) in elements.iter().enumerate() {
        for (j, other) in elements[..i].iter().enumerate() {
            if other.name == e.name && matches!(e.name.as_str(), "vertex" | "face" | "tristrips") {
                let _ = j;
                return Err(Error::format(
                    path,
                    Location::Line(e.line),
                    format!("one `{}` element", e.name),
                    "a second one",
                    "merge the elements or remove one",
                ));
            }
        }
    }
    let vi = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| {
            Error::format(
                path,
                Location::File,
                "an `element vertex <count>` in the header",
                "no vertex element",
                "is this a mesh? a PLY mesh declares its vertices first",
            )
        })?;
    let ve = &elements[vi];
    let mut roles = vec![Role::Skip; ve.props.len()];
    for (k, name) in ["x", "y", "z"].iter().enumerate() {
        match scalar(ve, &[name]) {
            Some(i) => roles[i] = Role::Position(k),
            None => {
                return Err(Error::format(
                    path,
                    Location::Line(ve.line),
                    format!("a scalar property `{name}` in the vertex element"),
                    format!("properties {}", names(ve)),
                    "the vertex element needs x, y and z",
                ))
            }
        }
    }
    let mut has_colours = false;
    match triple(
        ve,
        &[
            ["red", "green", "blue"],
            ["diffuse_red", "diffuse_green", "diffuse_blue"],
        ],
    ) {
        Ok(Some(c)) => {
            has_colours = true;
            for (k, i) in c.into_iter().enumerate() {
                roles[i] = Role::Colour(k);
            }
        }
        Ok(None) => {}
        Err(why) => warnings.add("colour", || {
            format!(
                "line {}: the vertex element has {why}: the colours are dropped",
                ve.line
            )
        }),
    }
    let mut normals_ok = false;
    match triple(ve, &[["nx", "ny", "nz"]]) {
        Ok(Some(n)) => {
            normals_ok = true;
            for i in n {
                roles[i] = Role::Normal;
            }
        }
        Ok(None) => {}
        Err(why) => warnings.add("normal", || {
            format!(
                "line {}: the vertex element has {why}: the normals are dropped",
                ve.line
            )
        }),
    }
    let uv = [
        ["u", "v"],
        ["s", "t"],
        ["texture_u", "texture_v"],
        ["texture_s", "texture_t"],
    ]
    .iter()
    .find(|[a, b]| scalar(ve, &[a]).is_some() && scalar(ve, &[b]).is_some());
    if let Some([a, b]) = uv {
        report.texture_coordinates = Some(format!("per vertex (`{a}`, `{b}`)"));
    }
    // The list of vertex indices of the face (or tristrips) element.
    let index_list = |e: &Element| {
        e.props.iter().position(|p| {
            (p.name == "vertex_indices" || p.name == "vertex_index")
                && matches!(p.kind, Kind::List(c, i) if c.is_int() && i.is_int())
        })
    };
    let fi = elements.iter().position(|e| e.name == "face");
    let si = match fi {
        Some(_) => None,
        None => elements.iter().position(|e| e.name == "tristrips"),
    };
    let mut face_list = None;
    if let Some(k) = fi.or(si) {
        let fe = &elements[k];
        match index_list(fe) {
            Some(li) => face_list = Some(li),
            None => {
                return Err(Error::format(
                    path,
                    Location::Line(fe.line),
                    format!(
                        "a property `list <int type> <int type> vertex_indices` in the {} element",
                        fe.name
                    ),
                    format!("properties {}", names(fe)),
                    "faces must list their vertex indices as integers",
                ))
            }
        }
        if fi.is_some() {
            if let Some(p) = fe
                .props
                .iter()
                .find(|p| p.name.contains("texcoord") && matches!(p.kind, Kind::List(..)))
            {
                report.texture_coordinates = Some(format!("per face corner (`{}`)", p.name));
            }
        }
    }
    // The element the triangles come from, and whether it holds strips.
    let tri_elem = fi.or(si);
    let strips = si.is_some();
    let ascii = encoding == Encoding::Ascii;
    for e in &elements {
        if !(e.name == "vertex"
            || Some(e.name.as_str()) == tri_elem.map(|k| elements[k].name.as_str()))
        {
            report
                .ignored
                .push(format!("element `{}` ({} items)", e.name, e.count));
        }
    }

    // An ASCII body must be text (checked first, so that binary garbage is
    // reported at its byte rather than as a short body).
    let mut body = match encoding {
        Encoding::Ascii => {
            let text = as_text(bytes, path, "ASCII PLY file")?;
            Body::Ascii {
                lines: TextLines::starting_at(text, body_start, header_lines),
                toks: Vec::new(),
                next: 0,
                line: header_lines,
            }
        }
        Encoding::BinaryLe | Encoding::BinaryBe => Body::Binary {
            data: bytes,
            pos: body_start,
            big: encoding == Encoding::BinaryBe,
        },
    };

    // Limits and sizes, before allocating.
    let nv = check_limit(
        path,
        Location::Line(ve.line),
        "vertices",
        ve.count,
        opts.max_vertices.min(u32::MAX as usize),
        "max_vertices",
    )?;
    let nf = match tri_elem {
        Some(k) => check_limit(
            path,
            Location::Line(elements[k].line),
            if strips { "triangle strips" } else { "faces" },
            elements[k].count,
            opts.max_triangles,
            "max_triangles",
        )?,
        None => 0,
    };
    let mut need = 0u64;
    for e in &elements {
        let each: u64 = e
            .props
            .iter()
            .map(|p| match (encoding, p.kind) {
                (Encoding::Ascii, _) => 2,
                (_, Kind::Scalar(s)) => s.size() as u64,
                (_, Kind::List(c, _)) => c.size() as u64,
            })
            .sum();
        need = need.saturating_add(e.count.saturating_mul(each));
        let room = if encoding == Encoding::Ascii {
            body_len + 1
        } else {
            body_len
        };
        if need > room {
            return Err(Error::format(
                path,
                Location::Line(e.line),
                format!(
                    "room for {} `{}` elements of at least {each} bytes each (with the elements before, {need} bytes)",
                    e.count, e.name
                ),
                format!("{body_len} bytes of data after the header"),
                "the count is wrong or the file is truncated",
            ));
        }
    }

    let mut positions: Vec<[f64; 3]> = Vec::with_capacity(nv);
    let mut colors: Option<Vec<[f32; 3]>> = has_colours.then(|| Vec::with_capacity(nv));
    let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(nf);
    let mut poly: Vec<u32> = Vec::new();
    let (mut polygons, mut dropped) = (0u64, 0u64);

    for (ei, e) in elements.iter().enumerate() {
        if e.props.is_empty() {
            // Nothing to read, however large the count.
            continue;
        }
        // An ASCII face line may carry other values after its vertex
        // indices than the header declares (MeshLab has written `texcoord`
        // lists so): the face's other properties are never used, so the
        // rest of such a line is dropped with a warning.
        let loose_faces = ascii && !strips && Some(ei) == tri_elem;
        for i in 0..e.count {
            body.start(path, e, i)?;
            let mut p = [0f64; 3];
            let mut c = [0f32; 3];
            let mut colour_ok = colors.is_some();
            let mut loose = false;
            for (pi, prop) in e.props.iter().enumerate() {
                let ctx = Ctx {
                    elem: &e.name,
                    i,
                    prop: &prop.name,
                };
                if loose_faces && face_list.is_some_and(|f| pi > f) {
                    let read = match prop.kind {
                        Kind::Scalar(t) => body.read(path, t, ctx).is_ok(),
                        Kind::List(ct, it) => match body.read(path, ct, ctx) {
                            Ok(Num::I(n)) if n >= 0 => body.skip(path, it, n as u64, ctx).is_ok(),
                            _ => false,
                        },
                    };
                    if !read {
                        loose = true;
                        break;
                    }
                    continue;
                }
                match prop.kind {
                    Kind::Scalar(t) => {
                        let at = body.loc();
                        let v = body.read(path, t, ctx)?;
                        if ei != vi {
                            continue;
                        }
                        match roles[pi] {
                            Role::Skip => {}
                            Role::Position(k) => {
                                let f = v.as_f64();
                                if !f.is_finite() {
                                    return Err(Error::format(
                                        path,
                                        at,
                                        format!("a finite {}", ctx.what()),
                                        format!("{f}"),
                                        "NaN and infinite positions are not allowed; fix or remove the vertex",
                                    ));
                                }
                                p[k] = f;
                            }
                            Role::Colour(k) if colour_ok => match color(v, t) {
                                Ok(x) => c[k] = x,
                                Err(range) => {
                                    colour_ok = false;
                                    warnings.add("colour", || {
                                        format!(
                                            "{at}: {} is {}, not {range}: the colours are dropped",
                                            ctx.what(),
                                            v.as_f64()
                                        )
                                    });
                                }
                            },
                            Role::Colour(_) => {}
                            Role::Normal => {
                                if normals_ok && !v.as_f64().is_finite() {
                                    normals_ok = false;
                                    warnings.add("normal", || {
                                        format!(
                                            "{at}: {} is {}: the normals are dropped",
                                            ctx.what(),
                                            v.as_f64()
                                        )
                                    });
                                }
                            }
                        }
                    }
                    Kind::List(ct, it) => {
                        let at = body.loc();
                        let n = match body.read(path, ct, ctx)? {
                            Num::I(n) if n >= 0 => n as u64,
                            v => {
                                return Err(Error::format(
                                    path,
                                    at,
                                    format!("a non-negative list length for {}", ctx.what()),
                                    format!("{}", v.as_f64()),
                                    "the file is corrupt",
                                ))
                            }
                        };
                        if Some(ei) == tri_elem && face_list == Some(pi) {
                            let before = triangles.len();
                            if strips {
                                read_strip(
                                    &mut body,
                                    path,
                                    it,
                                    n,
                                    nv,
                                    ctx,
                                    &mut poly,
                                    &mut triangles,
                                )?;
                            } else {
                                read_face(&mut body, path, it, n, nv, ctx, at.clone(), &mut poly)?;
                                if poly.len() < 3 {
                                    dropped += 1;
                                    let k = poly.len();
                                    warnings.add("short face", || {
                                        format!(
                                            "{at}: face {i} has {k} vertices (a face needs 3 or more): dropped"
                                        )
                                    });
                                } else {
                                    if poly.len() > 3 {
                                        polygons += 1;
                                    }
                                    for j in 1..poly.len() - 1 {
                                        triangles.push([poly[0], poly[j], poly[j + 1]]);
                                    }
                                }
                            }
                            if triangles.len() > opts.max_triangles && triangles.len() > before {
                                check_limit(
                                    path,
                                    at,
                                    "triangles after triangulation",
                                    triangles.len() as u64,
                                    opts.max_triangles,
                                    "max_triangles",
                                )?;
                            }
                        } else {
                            body.skip(path, it, n, ctx)?;
                        }
                    }
                }
            }
            // (The face element always has its index list: the header
            // check refuses it otherwise.)
            if loose_faces && (loose || body.values_left() > 0) {
                if let Some((line, k)) = body.discard_line() {
                    warnings.add("face line", || {
                        format!(
                            "line {line}: face {i} carries {k} values, which do not match the face properties the header (line {}) declares after its vertex indices ({}): the face's other properties are not read (they are not used)",
                            e.line,
                            e.props
                                .iter()
                                .skip(face_list.map_or(0, |f| f + 1))
                                .map(|p| format!("`{}`", p.name))
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    });
                }
            }
            body.finish(path, e, i)?;
            if ei == vi {
                positions.push(p);
                if !colour_ok {
                    colors = None;
                }
                if let Some(cs) = colors.as_mut() {
                    cs.push(c);
                }
            }
        }
    }
    body.end(path)?;
    report.file_vertices = nv as u64;
    report.file_faces = tri_elem.map_or(0, |k| elements[k].count);
    report.polygons = polygons;
    report.dropped_faces = dropped;
    report.colors = colors.is_some().then(|| "per vertex".to_string());
    report.normals = normals_ok.then(|| "per vertex (`nx`, `ny`, `nz`)".to_string());
    report.warnings = warnings.into_messages();
    Ok((
        Mesh {
            positions,
            triangles,
            colors,
        },
        report,
    ))
}

/// Reads the `n` indices of one face into `poly` (a face of fewer than 3
/// is read whole and left for the caller to drop).
#[allow(clippy::too_many_arguments)]
fn read_face(
    body: &mut Body<'_>,
    path: &Path,
    it: Scalar,
    n: u64,
    nv: usize,
    ctx: Ctx<'_>,
    _at: Location,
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
fn read_index(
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
fn read_strip(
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
fn color(v: Num, t: Scalar) -> std::result::Result<f32, &'static str> {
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
struct Ctx<'a> {
    elem: &'a str,
    i: u64,
    prop: &'a str,
}

impl Ctx<'_> {
    fn what(&self) -> String {
        format!("property `{}` of {} {}", self.prop, self.elem, self.i)
    }
}

/// The body of a PLY file being read.
enum Body<'a> {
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
    fn loc(&self) -> Location {
        match self {
            Body::Ascii { line, .. } => Location::Line(*line),
            Body::Binary { pos, .. } => Location::Byte(*pos as u64),
        }
    }

    /// Starts instance `i` of element `e` (ASCII: reads its line).
    fn start(&mut self, path: &Path, e: &Element, i: u64) -> Result<()> {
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
    fn read(&mut self, path: &Path, t: Scalar, ctx: Ctx<'_>) -> Result<Num> {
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
    fn ensure(&self, path: &Path, t: Scalar, n: u64, ctx: Ctx<'_>) -> Result<()> {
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
    fn skip(&mut self, path: &Path, t: Scalar, n: u64, ctx: Ctx<'_>) -> Result<()> {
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
    fn values_left(&self) -> usize {
        match self {
            Body::Ascii { toks, next, .. } => toks.len() - *next,
            Body::Binary { .. } => 0,
        }
    }

    /// ASCII: drops what is left of the current line and returns its line
    /// number and how many values it had; None for a binary body.
    fn discard_line(&mut self) -> Option<(usize, usize)> {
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
    fn finish(&mut self, path: &Path, e: &Element, i: u64) -> Result<()> {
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
    fn end(&mut self, path: &Path) -> Result<()> {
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

/// A parsed header.
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_start: usize,
    /// Lines in the header.
    lines: usize,
    /// Images named by `comment TextureFile <name>`.
    textures: Vec<String>,
}

/// Parses the header.
fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let first = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
    if first.trim_ascii() != b"ply" {
        let head: String = String::from_utf8_lossy(&bytes[..bytes.len().min(16)])
            .chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect();
        return Err(Error::format(
            path,
            Location::Line(1),
            "`ply` on the first line",
            if bytes.is_empty() {
                "an empty file".to_string()
            } else {
                format!("`{}`", head.trim())
            },
            "this is not a PLY file",
        ));
    }
    // Find the end of the `end_header` line.
    let mut pos = 0;
    let mut end = None;
    while pos < bytes.len() {
        let nl = bytes[pos..].iter().position(|&b| b == b'\n');
        let stop = nl.map_or(bytes.len(), |i| pos + i);
        let line = &bytes[pos..stop];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.trim_ascii_end() == b"end_header" {
            end = Some(nl.map_or(bytes.len(), |_| stop + 1));
            break;
        }
        pos = stop + 1;
    }
    let Some(body_start) = end else {
        return Err(Error::format(
            path,
            Location::File,
            "an `end_header` line",
            "end of file",
            "the header is incomplete or the file is truncated",
        ));
    };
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
                if t.len() != 3 || !(t[2] == "1.0" || t[2] == "1") {
                    return Err(bad(
                        "`format ascii 1.0`, `format binary_little_endian 1.0` or `format binary_big_endian 1.0`",
                        "only PLY version 1.0 exists",
                    ));
                }
                encoding = Some(match t[1] {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLe,
                    "binary_big_endian" => Encoding::BinaryBe,
                    _ => {
                        return Err(bad(
                            "`format ascii 1.0`, `format binary_little_endian 1.0` or `format binary_big_endian 1.0`",
                            "unknown PLY format",
                        ))
                    }
                });
            }
            Some("element") => {
                let count = match t.as_slice() {
                    [_, _, c] if super::bjut::is_uint_literal(c) => c.parse::<u64>().ok(),
                    _ => None,
                };
                let Some(count) = count else {
                    return Err(bad(
                        "`element <name> <count>`",
                        "the count must be a non-negative integer",
                    ));
                };
                elements.push(Element {
                    name: t[1].to_string(),
                    count,
                    props: Vec::new(),
                    line: n,
                });
            }
            Some("property") => {
                let Some(e) = elements.last_mut() else {
                    return Err(bad(
                        "an `element` line before the first `property`",
                        "properties belong to the element declared before them",
                    ));
                };
                let ty = |s: &str| {
                    Scalar::from_name(s).ok_or_else(|| {
                        bad(
                            "`property <type> <name>` or `property list <type> <type> <name>`",
                            "types are char, uchar, short, ushort, int, uint, float, double (or int8 ... float64)",
                        )
                    })
                };
                let (kind, name) = match t.as_slice() {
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
                    _ => {
                        return Err(bad(
                            "`property <type> <name>` or `property list <type> <type> <name>`",
                            "fix the property declaration",
                        ))
                    }
                };
                if e.props.iter().any(|p| p.name == *name) {
                    return Err(bad(
                        "a property name not already used in this element",
                        "property names must be unique",
                    ));
                }
                e.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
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

/// Writes `mesh` as binary little-endian PLY: `double x y z`, `uchar red
/// green blue` when it has colours, and faces as `list uchar uint
/// vertex_indices`. Positions are stored bit for bit.
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    let nv = mesh.positions.len();
    let nf = mesh.triangles.len();
    let mut header =
        String::from("ply\nformat binary_little_endian 1.0\ncomment written by facecorpus\n");
    header.push_str(&format!("element vertex {nv}\n"));
    header.push_str("property double x\nproperty double y\nproperty double z\n");
    if mesh.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    header.push_str(&format!("element face {nf}\n"));
    header.push_str("property list uchar uint vertex_indices\nend_header\n");
    let vsize = 24 + if mesh.colors.is_some() { 3 } else { 0 };
    let mut out = Vec::with_capacity(header.len() + nv * vsize + nf * 13);
    out.extend_from_slice(header.as_bytes());
    for (i, p) in mesh.positions.iter().enumerate() {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(colors) = &mesh.colors {
            let c = colors.get(i).copied().unwrap_or([0.0; 3]);
            out.extend_from_slice(&[to_u8(c[0]), to_u8(c[1]), to_u8(c[2])]);
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for i in t {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn p() -> PathBuf {
        PathBuf::from("/scans/m.ply")
    }

    fn opts() -> ReadOptions {
        ReadOptions::default()
    }

    fn err(b: &[u8]) -> String {
        let e = parse(b, &p(), &opts())
            .expect_err("expected an error")
            .to_string();
        assert!(e.contains("/scans/m.ply"), "no path in: {e}");
        e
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

    #[test]
    fn round_trip_binary_is_exact() {
        for colors in [false, true] {
            let m = sample_mesh(colors);
            let back = parse(&to_bytes(&m), &p(), &opts()).unwrap();
            for (a, b) in back.positions.iter().zip(&m.positions) {
                for k in 0..3 {
                    assert_eq!(a[k].to_bits(), b[k].to_bits());
                }
            }
            assert_eq!(back, m);
        }
    }

    const ASCII: &str = "ply\r\nformat ascii 1.0\ncomment hand made\nobj_info x\n\
        element vertex 4\nproperty float x\nproperty float y\nproperty double z\n\
        property float nx\nproperty list uchar int tags\n\
        property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n\
        element edge 1\nproperty int vertex1\nproperty int vertex2\n\
        element face 2\nproperty list uchar int vertex_indices\nproperty int flags\n\
        end_header\n\
        0 0 0.1 nan 0 255 0 0 255\n\
        1 0 0 1 2 7 8 0 255 0 255\n\
        \n\
        1 1 0 1 0 0 0 255 255\n\
        0 1 0 1 1 9 10 20 30 0\n\
        0 1\n\
        4 0 1 2 3 5\n\
        3 3 2 1 0\n";

    #[test]
    fn ascii_with_skipped_properties_and_elements() {
        let m = parse(ASCII.as_bytes(), &p(), &opts()).unwrap();
        assert_eq!(
            m.positions,
            vec![[0., 0., 0.1], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]]
        );
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [3, 2, 1]]);
        let c = m.colors.unwrap();
        assert_eq!(c[0], [1.0, 0.0, 0.0]);
        assert_eq!(c[3], [10.0 / 255.0, 20.0 / 255.0, 30.0 / 255.0]);
    }

    /// A binary file with float positions, skipped scalars and lists, an
    /// element between vertices and faces, and int list lengths.
    fn binary_file() -> Vec<u8> {
        let mut b = b"ply\nformat binary_little_endian 1.0\n\
            element vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
            property double quality\nproperty list ushort short junk\nproperty float red\nproperty float green\nproperty float blue\n\
            element material 2\nproperty list int uint ids\n\
            element face 2\nproperty uchar flags\nproperty list int uint vertex_index\n\
            end_header\n"
            .to_vec();
        let verts: [([f32; 3], &[i16], [f32; 3]); 3] = [
            ([0.5, -1.25, 3.0], &[1, 2], [0.0, 0.5, 1.0]),
            ([1.0, 0.0, 0.0], &[], [1.0, 1.0, 1.0]),
            ([0.0, 1.0, 0.1], &[-3], [0.25, 0.0, 0.0]),
        ];
        for (p, junk, c) in verts {
            for x in p {
                b.extend_from_slice(&x.to_le_bytes());
            }
            b.extend_from_slice(&7.5f64.to_le_bytes());
            b.extend_from_slice(&(junk.len() as u16).to_le_bytes());
            for j in junk {
                b.extend_from_slice(&j.to_le_bytes());
            }
            for x in c {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        for ids in [&[4u32, 5, 6][..], &[]] {
            b.extend_from_slice(&(ids.len() as i32).to_le_bytes());
            for i in ids {
                b.extend_from_slice(&i.to_le_bytes());
            }
        }
        for f in [&[0u32, 1, 2][..], &[2, 1, 0, 1]] {
            b.push(9);
            b.extend_from_slice(&(f.len() as i32).to_le_bytes());
            for i in f {
                b.extend_from_slice(&i.to_le_bytes());
            }
        }
        b
    }

    #[test]
    fn binary_with_skipped_properties_and_elements() {
        let m = parse(&binary_file(), &p(), &opts()).unwrap();
        assert_eq!(m.positions[0], [0.5, -1.25, 3.0]);
        assert_eq!(m.positions[2], [0.0, 1.0, 0.1f32 as f64]);
        assert_eq!(m.triangles, vec![[0, 1, 2], [2, 1, 0], [2, 0, 1]]);
        assert_eq!(m.colors.unwrap()[2], [0.25, 0.0, 0.0]);
    }

    #[test]
    fn truncated_or_overlong_binary_gives_the_byte() {
        let b = binary_file();
        let header_len = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        // Cut inside the last face's last index.
        // Cut inside the last face's last index: its 4 indices (16 bytes) no
        // longer fit, reported where they start.
        let cut = b.len() - 2;
        let e = err(&b[..cut]);
        assert!(
            e.contains(&format!("byte {}", b.len() - 16)) && e.contains("truncated"),
            "{e}"
        );
        // A byte too many.
        let mut long = b.clone();
        long.push(0);
        let e = err(&long);
        assert!(e.contains(&format!("byte {}", b.len())), "{e}");
        // Every prefix fails cleanly.
        for cut in 0..b.len() {
            let r = parse(&b[..cut], &p(), &opts());
            assert!(r.is_err(), "prefix {cut} of {} parsed", b.len());
            if cut > header_len {
                let e = r.unwrap_err().to_string();
                assert!(e.contains("byte") || e.contains("room for"), "{e}");
            }
        }
    }

    #[test]
    fn header_errors() {
        let h = |body: &str| format!("ply\nformat ascii 1.0\n{body}end_header\n");
        let cases: Vec<(String, &str, &str)> = vec![
            ("plx\n".into(), "line 1", "`ply`"),
            ("ply\nformat ascii 1.0\nelement vertex 0\n".into(), "whole file", "end_header"),
            ("ply\nelement vertex 0\nend_header\n".into(), "line 2", "format"),
            (h("property float x\n"), "line 3", "element"),
            (h("element vertex 1\nproperty float32 x\nproperty half y\n"), "line 5", "types"),
            (h("element vertex 1\nproperty float x\nproperty float y\n"), "line 3", "`z`"),
            (h("element vertex x\n"), "line 3", "count"),
            (h("element vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar float vertex_indices\n"), "line 7", "vertex_indices"),
            (h("element vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list float int vertex_indices\n"), "line 8", "integer type"),
            (h("element vertex 0\nproperty float x\nproperty float x\n"), "line 5", "unique"),
            (h("bogus line\n"), "line 3", "header line"),
            ("ply\nformat binary_middle_endian 1.0\nend_header\n".into(), "line 2", "unknown PLY format"),
            (h("element face 0\nproperty list uchar int vertex_indices\n"), "whole file", "vertex"),
        ];
        for (s, at, what) in cases {
            let e = err(s.as_bytes());
            assert!(e.contains(at) && e.contains(what), "{s:?}: {e}");
        }
    }

    #[test]
    fn ascii_body_errors() {
        let head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                    element face 1\nproperty list uchar uint vertex_indices\nend_header\n";
        let ok = "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        assert_eq!(
            parse(format!("{head}{ok}").as_bytes(), &p(), &opts())
                .unwrap()
                .triangles,
            vec![[0, 1, 2]]
        );
        let cases: &[(&str, &str)] = &[
            ("0 0 0\n1 0 0 5\n0 1 0\n3 0 1 2\n", "line 11"),
            ("0 0 0\n1 0\n0 1 0\n3 0 1 2\n", "line 11"),
            ("0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", "line 11"),
            ("0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", "line 11"),
            ("0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "line 13"),
            ("0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n", "line 13"),
            ("0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", "line 13"),
            ("0 0 0\n1 0 0\n0 1 0      \n", "line 13"),
            ("0 0 0\n1 0 0\n0 1 0\n3 0 1 2\nextra\n", "line 14"),
            ("0 0 0\n1 0 0\n0 1 0\n300 0 1 2\n", "line 13"),
        ];
        for (body, at) in cases {
            let e = err(format!("{head}{body}").as_bytes());
            assert!(e.contains(at), "{body:?}: {e}");
        }
        let mut b = format!("{head}0 0 0\n").into_bytes();
        b.extend_from_slice(&[0xff, 0x00]);
        let e = err(&b);
        assert!(
            e.contains(&format!("byte {}", head.len() + 6)) && e.contains("UTF-8"),
            "{e}"
        );
    }

    #[test]
    fn colour_ranges() {
        let head = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
                    property float red\nproperty float green\nproperty float blue\nend_header\n";
        let m = parse(format!("{head}0 0 0 0.5 1 0\n").as_bytes(), &p(), &opts()).unwrap();
        assert_eq!(m.colors.unwrap()[0], [0.5, 1.0, 0.0]);
        let (m, r) =
            parse_with_report(format!("{head}0 0 0 0.5 255 0\n").as_bytes(), &p(), &opts())
                .unwrap();
        assert!(m.colors.is_none());
        assert_eq!(
            r.warnings,
            ["line 11: property `green` of vertex 0 is 255, not a number from 0 to 1: the colours are dropped"]
        );
    }

    #[test]
    fn counts_beyond_limits_or_file_size_fail_before_allocating() {
        let e = err(b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
        assert!(e.contains("line 3") && e.contains("bytes"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement junk 99999999999\nproperty uchar a\nend_header\n0 0 0\n");
        assert!(e.contains("line 7") && e.contains("bytes"), "{e}");
        let b = to_bytes(&sample_mesh(true));
        let o = ReadOptions {
            max_vertices: 3,
            ..opts()
        };
        let e = parse(&b, &p(), &o).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("max_vertices"), "{e}");
        let o = ReadOptions {
            max_triangles: 2,
            ..opts()
        };
        let e = parse(&b, &p(), &o).unwrap_err().to_string();
        assert!(e.contains("line 11") && e.contains("max_triangles"), "{e}");
        // A huge list length in a skipped element is refused, not allocated.
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement blob 1\nproperty list uint double data\nend_header\n".to_vec();
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = err(&b);
        assert!(e.contains("byte") && e.contains("list items"), "{e}");
    }

    #[test]
    fn empty_elements_with_huge_counts_are_skipped_at_once() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement nothing 18446744073709551615\n\
            element vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
            .to_vec();
        for x in [1.0f64, 2.0, 3.0] {
            b.extend_from_slice(&x.to_le_bytes());
        }
        let m = parse(&b, &p(), &opts()).unwrap();
        assert_eq!(m.positions, vec![[1.0, 2.0, 3.0]]);
    }

    #[test]
    fn no_panic_on_arbitrary_prefixes() {
        for b in [to_bytes(&sample_mesh(true)), ASCII.as_bytes().to_vec()] {
            for cut in 0..b.len() {
                let _ = parse(&b[..cut], &p(), &opts());
            }
        }
    }
}
