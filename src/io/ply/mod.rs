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

mod body;
mod header;
mod layout;

use crate::error::{Error, Location, Result};
use crate::io::text::{as_text, check_limit, to_u8, TextLines};
use crate::io::{ReadOptions, ReadReport, Warnings};
use crate::mesh::Mesh;
use body::{color, read_face, read_strip, Body, Ctx, Num};
use header::{parse_header, Element, Encoding, Header, Kind, Scalar};
use layout::{Layout, Role};
use std::path::Path;

/// Reads a PLY file (ASCII or binary), keeping the file's vertex order and
/// exact positions.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    let bytes = crate::io::text::read_file(path)?;
    parse(&bytes, path, opts)
}

/// Parses the bytes of a PLY file; `path` is used in errors only.
pub fn parse(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<Mesh> {
    parse_with_report(bytes, path, opts).map(|(m, _)| m)
}

/// [`parse`], also saying what was read and dropped.
pub fn parse_with_report(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    let Header {
        encoding,
        elements,
        body_start,
        lines: header_lines,
        textures,
    } = parse_header(bytes, path)?;
    let body_len = (bytes.len() - body_start) as u64;
    let mut warnings = Warnings::default();
    let mut report = ReadReport {
        variant: encoding.name().into(),
        textures,
        ..Default::default()
    };
    let layout = Layout::of(&elements, path, &mut warnings, &mut report)?;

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
    let (nv, nf) = check_sizes(&elements, &layout, encoding, body_len, path, opts)?;

    let reading = Reading {
        path,
        opts,
        layout: &layout,
        nv,
    };
    let mut out = Out {
        positions: Vec::with_capacity(nv),
        colors: layout.has_colours.then(|| Vec::with_capacity(nv)),
        triangles: Vec::with_capacity(nf),
        poly: Vec::new(),
        polygons: 0,
        dropped: 0,
        normals_ok: layout.normals_ok,
        warnings,
    };
    for (ei, e) in elements.iter().enumerate() {
        if e.props.is_empty() {
            // Nothing to read, however large the count.
            continue;
        }
        // An ASCII face line may carry other values after its vertex
        // indices than the header declares (MeshLab has written `texcoord`
        // lists so): the face's other properties are never used, so the
        // rest of such a line is dropped with a warning.
        let loose_faces =
            encoding == Encoding::Ascii && !layout.strips && Some(ei) == layout.tri_elem;
        for i in 0..e.count {
            reading.instance(&mut body, &mut out, e, ei, i, loose_faces)?;
        }
    }
    body.end(path)?;
    report.file_vertices = nv as u64;
    report.file_faces = layout.tri_elem.map_or(0, |k| elements[k].count);
    report.polygons = out.polygons;
    report.dropped_faces = out.dropped;
    report.colors = out.colors.is_some().then(|| "per vertex".to_string());
    report.normals = out
        .normals_ok
        .then(|| "per vertex (`nx`, `ny`, `nz`)".to_string());
    report.warnings = out.warnings.into_messages();
    Ok((
        Mesh {
            positions: out.positions,
            triangles: out.triangles,
            colors: out.colors,
        },
        report,
    ))
}

/// Checks the vertex and triangle counts against the limits and every
/// element's smallest size against the body, before allocating; returns
/// the counts of vertices and of faces (or strips).
fn check_sizes(
    elements: &[Element],
    layout: &Layout,
    encoding: Encoding,
    body_len: u64,
    path: &Path,
    opts: &ReadOptions,
) -> Result<(usize, usize)> {
    let ve = &elements[layout.vi];
    let nv = check_limit(
        path,
        Location::Line(ve.line),
        "vertices",
        ve.count,
        opts.max_vertices.min(u32::MAX as usize),
        "max_vertices",
    )?;
    let nf = match layout.tri_elem {
        Some(k) => check_limit(
            path,
            Location::Line(elements[k].line),
            if layout.strips {
                "triangle strips"
            } else {
                "faces"
            },
            elements[k].count,
            opts.max_triangles,
            "max_triangles",
        )?,
        None => 0,
    };
    let mut need = 0u64;
    for e in elements {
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
    Ok((nv, nf))
}

/// What stays the same while the body is read.
struct Reading<'a> {
    path: &'a Path,
    opts: &'a ReadOptions,
    layout: &'a Layout,
    /// Vertices in the file.
    nv: usize,
}

/// What the body is read into.
struct Out {
    positions: Vec<[f64; 3]>,
    colors: Option<Vec<[f32; 3]>>,
    triangles: Vec<[u32; 3]>,
    /// The current face's indices.
    poly: Vec<u32>,
    /// Faces with more than 3 vertices (triangulated).
    polygons: u64,
    /// Faces with fewer than 3 vertices (dropped).
    dropped: u64,
    normals_ok: bool,
    warnings: Warnings,
}

/// One vertex being read.
struct Vertex {
    p: [f64; 3],
    c: [f32; 3],
    /// The colours are still kept.
    colour_ok: bool,
}

impl Reading<'_> {
    /// Reads instance `i` of element `e` (the `ei`-th); `loose_faces`: the
    /// values after a face's index list may differ from the header's.
    fn instance(
        &self,
        body: &mut Body<'_>,
        out: &mut Out,
        e: &Element,
        ei: usize,
        i: u64,
        loose_faces: bool,
    ) -> Result<()> {
        let (path, layout) = (self.path, self.layout);
        body.start(path, e, i)?;
        let mut vertex = Vertex {
            p: [0.0; 3],
            c: [0.0; 3],
            colour_ok: out.colors.is_some(),
        };
        let mut loose = false;
        for (pi, prop) in e.props.iter().enumerate() {
            let ctx = Ctx {
                elem: &e.name,
                i,
                prop: &prop.name,
            };
            if loose_faces && layout.face_list.is_some_and(|f| pi > f) {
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
                    if ei == layout.vi {
                        self.vertex_value(&mut vertex, out, layout.roles[pi], (v, t), at, ctx)?;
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
                    if Some(ei) == layout.tri_elem && layout.face_list == Some(pi) {
                        self.triangles(body, out, it, n, ctx, at)?;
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
                out.warnings.add("face line", || {
                    format!(
                        "line {line}: face {i} carries {k} values, which do not match the face properties the header (line {}) declares after its vertex indices ({}): the face's other properties are not read (they are not used)",
                        e.line,
                        e.props
                            .iter()
                            .skip(layout.face_list.map_or(0, |f| f + 1))
                            .map(|p| format!("`{}`", p.name))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                });
            }
        }
        body.finish(path, e, i)?;
        if ei == layout.vi {
            out.positions.push(vertex.p);
            if !vertex.colour_ok {
                out.colors = None;
            }
            if let Some(cs) = out.colors.as_mut() {
                cs.push(vertex.c);
            }
        }
        Ok(())
    }

    /// Takes value `v` (of type `t`, read at `at`) of a vertex property
    /// with role `role`: a position must be finite, a bad colour drops the
    /// colours and a non-finite normal the normals, with a warning.
    fn vertex_value(
        &self,
        vertex: &mut Vertex,
        out: &mut Out,
        role: Role,
        (v, t): (Num, Scalar),
        at: Location,
        ctx: Ctx<'_>,
    ) -> Result<()> {
        match role {
            Role::Skip => {}
            Role::Position(k) => {
                let f = v.as_f64();
                if !f.is_finite() {
                    return Err(Error::format(
                        self.path,
                        at,
                        format!("a finite {}", ctx.what()),
                        format!("{f}"),
                        "NaN and infinite positions are not allowed; fix or remove the vertex",
                    ));
                }
                vertex.p[k] = f;
            }
            Role::Colour(k) if vertex.colour_ok => match color(v, t) {
                Ok(x) => vertex.c[k] = x,
                Err(range) => {
                    vertex.colour_ok = false;
                    out.warnings.add("colour", || {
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
                if out.normals_ok && !v.as_f64().is_finite() {
                    out.normals_ok = false;
                    out.warnings.add("normal", || {
                        format!(
                            "{at}: {} is {}: the normals are dropped",
                            ctx.what(),
                            v.as_f64()
                        )
                    });
                }
            }
        }
        Ok(())
    }

    /// Reads the `n` indices (of type `it`, the list's count read at `at`)
    /// of one face or strip and appends its triangles: a face of fewer
    /// than 3 vertices is dropped with a warning, a polygon
    /// fan-triangulated.
    fn triangles(
        &self,
        body: &mut Body<'_>,
        out: &mut Out,
        it: Scalar,
        n: u64,
        ctx: Ctx<'_>,
        at: Location,
    ) -> Result<()> {
        let (path, nv) = (self.path, self.nv);
        let before = out.triangles.len();
        if self.layout.strips {
            read_strip(
                body,
                path,
                it,
                n,
                nv,
                ctx,
                &mut out.poly,
                &mut out.triangles,
            )?;
        } else {
            read_face(body, path, it, n, nv, ctx, &mut out.poly)?;
            let poly = &out.poly;
            if poly.len() < 3 {
                out.dropped += 1;
                let k = poly.len();
                let i = ctx.i;
                out.warnings.add("short face", || {
                    format!("{at}: face {i} has {k} vertices (a face needs 3 or more): dropped")
                });
            } else {
                if poly.len() > 3 {
                    out.polygons += 1;
                }
                for j in 1..poly.len() - 1 {
                    out.triangles.push([poly[0], poly[j], poly[j + 1]]);
                }
            }
        }
        let max = self.opts.max_triangles;
        if out.triangles.len() > max && out.triangles.len() > before {
            check_limit(
                path,
                at,
                "triangles after triangulation",
                out.triangles.len() as u64,
                max,
                "max_triangles",
            )?;
        }
        Ok(())
    }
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
    use crate::io::test_support::Reader;
    use std::path::PathBuf;

    fn p() -> PathBuf {
        PathBuf::from("/scans/m.ply")
    }

    const READER: Reader = Reader {
        parse,
        path: "/scans/m.ply",
    };

    fn opts() -> ReadOptions {
        ReadOptions::default()
    }

    /// The error message of parsing `b`, checked to name the file.
    fn err(b: &[u8]) -> String {
        READER.refuses(b, &opts(), &[])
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
        READER.over_limits(&b, (3, "line 4"), (2, "line 11", "max_triangles"));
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
        READER.every_prefix(&to_bytes(&sample_mesh(true)));
        READER.every_prefix(ASCII.as_bytes());
    }
}
