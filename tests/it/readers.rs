//! The mesh readers on the cases of issue 22: every file here is made by
//! the test itself. Each case asserts the exact warning (data dropped, the
//! mesh read) or the exact error (the file refused); `robust` runs the
//! same garbage, prefix and limit checks on every format's fixture.

use crate::common;

use facecorpus::io::{self, Format, ReadOptions, ReadReport};
use facecorpus::mesh::Mesh;
use std::ffi::OsStr;
use std::path::Path;

/// Reads `bytes` as the file `/scans/<name>` (format from the extension).
fn read(name: &str, bytes: &[u8]) -> Result<(Mesh, ReadReport), String> {
    read_with(name, bytes, &ReadOptions::default())
}

fn read_with(name: &str, bytes: &[u8], o: &ReadOptions) -> Result<(Mesh, ReadReport), String> {
    let path = Path::new("/scans").join(name);
    io::parse_mesh_with_report(bytes, &path, None, o).map_err(|e| e.to_string())
}

/// The mesh and report of a file that must be read.
fn ok(name: &str, bytes: &[u8]) -> (Mesh, ReadReport) {
    read(name, bytes).unwrap_or_else(|e| panic!("{name} refused: {e}"))
}

/// The error of a file that must be refused.
fn refused(name: &str, bytes: &[u8]) -> String {
    match read(name, bytes) {
        Ok((m, r)) => panic!(
            "{name} was read ({} vertices, warnings {:?})",
            m.n_vertices(),
            r.warnings
        ),
        Err(e) => e,
    }
}

/// The same garbage, prefix and limit checks for every format: no input
/// panics; no prefix of a valid file reads more triangles than the file;
/// garbage with a NUL byte appended is refused; a limit one below the
/// file's counts is refused naming the limit.
fn robust(name: &str, bytes: &[u8]) {
    let (m, _) = ok(name, bytes);
    assert!(m.n_triangles() > 0, "{name}: the fixture has no triangles");
    for cut in 0..bytes.len() {
        if let Ok((p, _)) = read(name, &bytes[..cut]) {
            assert!(
                p.n_triangles() <= m.n_triangles(),
                "{name}: the prefix of {cut} bytes has more triangles than the file"
            );
        }
    }
    // Every byte flipped, one at a time, and runs of garbage.
    for i in 0..bytes.len() {
        for x in [0x00u8, 0xff, b'\n', b'-', b'9'] {
            let mut b = bytes.to_vec();
            b[i] = x;
            let _ = read(name, &b);
        }
    }
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    for len in [1usize, 7, 84, 200, 1000] {
        let g: Vec<u8> = (0..len)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                seed as u8
            })
            .collect();
        let _ = read(name, &g);
        let mut b = bytes.to_vec();
        b.push(0);
        b.extend_from_slice(&g);
        assert!(
            read(name, &b).is_err(),
            "{name}: {len} garbage bytes appended were accepted"
        );
    }
    let o = ReadOptions {
        max_vertices: m.n_vertices() - 1,
        ..Default::default()
    };
    let e = read_with(name, bytes, &o)
        .expect_err("max_vertices")
        .to_string();
    assert!(e.contains("max_vertices"), "{name}: {e}");
    let o = ReadOptions {
        max_triangles: m.n_triangles() - 1,
        ..Default::default()
    };
    let e = read_with(name, bytes, &o)
        .expect_err("max_triangles")
        .to_string();
    assert!(e.contains("max_triangles"), "{name}: {e}");
}

/// A unit cube: 8 vertices, 6 quads (outward, counter-clockwise).
const CUBE_V: [[f64; 3]; 8] = [
    [0., 0., 0.],
    [1., 0., 0.],
    [1., 1., 0.],
    [0., 1., 0.],
    [0., 0., 1.],
    [1., 0., 1.],
    [1., 1., 1.],
    [0., 1., 1.],
];
const CUBE_F: [[u32; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

/// The cube's triangles, each quad fanned around its first vertex.
fn cube_triangles() -> Vec<[u32; 3]> {
    CUBE_F
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect()
}

// --------------------------------------------------------------------- PLY

/// A PLY header; `vertex` and `face` are the property lines of the two
/// elements.
fn ply_header(format: &str, nv: usize, vertex: &str, nf: usize, face: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment made by tests/readers.rs\nobj_info a cube\n\
         element vertex {nv}\n{vertex}element face {nf}\n{face}end_header\n"
    )
}

/// The cube as PLY with MeshLab's layout: positions, normals, colours and
/// quality per vertex; per face the indices, then a `texcoord` list and a
/// flag; ascii, binary little- or big-endian.
fn meshlab_cube(format: &str) -> Vec<u8> {
    let vertex = "property float x\nproperty float y\nproperty float z\n\
                  property float nx\nproperty float ny\nproperty float nz\n\
                  property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n\
                  property float quality\n";
    let face = "property list uchar int vertex_indices\nproperty list uchar float texcoord\nproperty int flags\n";
    let mut b = ply_header(format, 8, vertex, 6, face).into_bytes();
    let big = format == "binary_big_endian";
    let f32b = |x: f32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    let i32b = |x: i32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    for (i, p) in CUBE_V.iter().enumerate() {
        let n = p.map(|c| (c - 0.5) as f32);
        let c = [(i * 30) as u8, 200, 7, 255];
        if format == "ascii" {
            b.extend(
                format!(
                    "{} {} {} {} {} {} {} {} {} {} 0.5\n",
                    p[0], p[1], p[2], n[0], n[1], n[2], c[0], c[1], c[2], c[3]
                )
                .bytes(),
            );
        } else {
            for x in p.iter().map(|&x| x as f32).chain(n) {
                b.extend(f32b(x));
            }
            b.extend(c);
            b.extend(f32b(0.5));
        }
    }
    for q in CUBE_F {
        let uv: Vec<f32> = (0..8).map(|k| k as f32 / 8.0).collect();
        if format == "ascii" {
            let uvs: Vec<String> = uv.iter().map(|x| x.to_string()).collect();
            b.extend(
                format!(
                    "4 {} {} {} {} 8 {} 0\n",
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                    uvs.join(" ")
                )
                .bytes(),
            );
        } else {
            b.push(4);
            for i in q {
                b.extend(i32b(i as i32));
            }
            b.push(8);
            for x in uv {
                b.extend(f32b(x));
            }
            b.extend(i32b(0));
        }
    }
    b
}

#[test]
fn ply_any_layout_in_every_encoding_reads_the_same_mesh() {
    for (format, variant) in [
        ("ascii", "PLY ascii"),
        ("binary_little_endian", "PLY binary little-endian"),
        ("binary_big_endian", "PLY binary big-endian"),
    ] {
        let (m, r) = ok("cube.ply", &meshlab_cube(format));
        assert_eq!(m.positions, CUBE_V.to_vec(), "{format}");
        assert_eq!(m.triangles, cube_triangles(), "{format}");
        assert_eq!(
            m.colors.as_ref().unwrap()[1],
            [30.0 / 255.0, 200.0 / 255.0, 7.0 / 255.0]
        );
        assert_eq!(r.variant, variant);
        assert_eq!(
            (r.file_vertices, r.file_faces, r.polygons, r.dropped_faces),
            (8, 6, 6, 0)
        );
        assert_eq!(r.colors.as_deref(), Some("per vertex"));
        assert_eq!(r.normals.as_deref(), Some("per vertex (`nx`, `ny`, `nz`)"));
        assert_eq!(
            r.texture_coordinates.as_deref(),
            Some("per face corner (`texcoord`)")
        );
        assert!(r.warnings.is_empty(), "{format}: {:?}", r.warnings);
        robust("cube.ply", &meshlab_cube(format));
    }
}

#[test]
fn ply_ascii_face_lines_that_do_not_match_the_header_after_their_indices_keep_the_faces() {
    // MeshLab (VCG) has written ASCII face lines whose values after the
    // vertex indices do not match the face properties of the header: here
    // a `texcoord` list and four colour bytes declared, 10 more values
    // written. The indices are read; the rest of each line is dropped
    // with one warning.
    let face = "property list uchar int vertex_indices\nproperty list uchar float texcoord\n\
                property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n";
    let vertex = "property float x\nproperty float y\nproperty float z\n";
    let mut s = ply_header("ascii", 8, vertex, 6, face);
    for p in CUBE_V {
        s += &format!("{} {} {}\n", p[0], p[1], p[2]);
    }
    for q in CUBE_F {
        s += &format!(
            "4 {} {} {} {} 8 0 0 1 0 1 1 0 1 9 1 1 1 1 1 1 1 1 1\n",
            q[0], q[1], q[2], q[3]
        );
    }
    let (m, r) = ok("meshlab.ply", s.as_bytes());
    assert_eq!(m.positions, CUBE_V.to_vec());
    assert_eq!(m.triangles, cube_triangles());
    assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
    assert!(
        r.warnings[0].starts_with("line 25: face 0 carries 24 values")
            && r.warnings[0].contains("the header (line 9) declares")
            && r.warnings[0].contains("(`texcoord`, `red`, `green`, `blue`, `alpha`)")
            && r.warnings[0].ends_with("(and 5 more like it)"),
        "{:?}",
        r.warnings
    );
    robust("meshlab.ply", s.as_bytes());
    // A line too short for its own indices is still refused, with its line.
    let short = s.replacen("4 0 ", "4 0\n", 1);
    let e = refused("short.ply", short.as_bytes());
    assert!(e.contains("line 25"), "{e}");
}

#[test]
fn ply_properties_are_found_by_name_in_any_order() {
    // z before x, colours before positions, `diffuse_*` colours, extra
    // elements before and after, a texture named in a comment.
    let s = "ply\nformat ascii 1.0\ncomment TextureFile skin map.png\n\
             element material 1\nproperty list uchar uchar name\n\
             element vertex 3\nproperty double diffuse_blue\nproperty double z\nproperty uint id\n\
             property double y\nproperty double diffuse_red\nproperty double x\nproperty double diffuse_green\n\
             property float u\nproperty float v\n\
             element face 1\nproperty uchar flags\nproperty list uint uint vertex_index\n\
             element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n\
             3 1 2 3\n\
             0.25 3 7 2 1 1 0.5 0 0\n\
             0 -0.0 8 1e-3 0 5.5 1 1 0\n\
             1 0.1 9 0 0 0 0 0 1\n\
             9 3 2 1 0\n\
             0 1\n";
    let (m, r) = ok("scan.ply", s.as_bytes());
    assert_eq!(
        m.positions,
        vec![[1.0, 2.0, 3.0], [5.5, 1e-3, -0.0], [0.0, 0.0, 0.1]]
    );
    assert_eq!(m.triangles, vec![[2, 1, 0]]);
    assert_eq!(m.colors.unwrap()[0], [1.0, 0.5, 0.25]);
    assert_eq!(r.textures, ["skin map.png"]);
    assert_eq!(
        r.texture_coordinates.as_deref(),
        Some("per vertex (`u`, `v`)")
    );
    assert_eq!(
        r.ignored,
        ["element `material` (1 items)", "element `edge` (1 items)"]
    );
}

#[test]
fn ply_triangle_strips_keep_their_orientation() {
    let s = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n\
             element tristrips 1\nproperty list int int vertex_indices\nend_header\n\
             0 0 0\n1 0 0\n0 1 0\n1 1 0\n2 1 0\n8 0 1 2 3 -1 1 3 4\n";
    let (m, _) = ok("strip.ply", s.as_bytes());
    assert_eq!(m.triangles, vec![[0, 1, 2], [2, 1, 3], [1, 3, 4]]);
}

/// A binary little-endian triangle pair with float colours and normals,
/// each value given, to damage one at a time.
fn ply_pair(colour: [f32; 3], normal: [f32; 3], position: [f32; 3], faces: &[&[i32]]) -> Vec<u8> {
    let vertex = "property float x\nproperty float y\nproperty float z\n\
                  property float red\nproperty float green\nproperty float blue\n\
                  property float nx\nproperty float ny\nproperty float nz\n";
    let mut b = ply_header(
        "binary_little_endian",
        4,
        vertex,
        faces.len(),
        "property list uchar int vertex_indices\n",
    )
    .into_bytes();
    let v = [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.], position];
    for (i, p) in v.iter().enumerate() {
        let (c, n) = if i == 3 {
            (colour, normal)
        } else {
            ([0.5; 3], [0., 0., 1.])
        };
        for x in p.iter().chain(&c).chain(&n) {
            b.extend(x.to_le_bytes());
        }
    }
    for f in faces {
        b.push(f.len() as u8);
        for i in *f {
            b.extend(i.to_le_bytes());
        }
    }
    b
}

#[test]
fn ply_broken_optional_data_is_dropped_with_a_warning() {
    let good = ply_pair(
        [0.5; 3],
        [0., 0., 1.],
        [1., 1., 0.],
        &[&[0, 1, 3], &[0, 3, 2]],
    );
    let (m, r) = ok("pair.ply", &good);
    assert!(m.colors.is_some() && r.warnings.is_empty());
    let header = good.len() - 4 * 36 - 2 * 13;

    let (m, r) = ok(
        "pair.ply",
        &ply_pair(
            [0.5, f32::NAN, 0.5],
            [0., 0., 1.],
            [1., 1., 0.],
            &[&[0, 1, 3], &[0, 3, 2]],
        ),
    );
    assert!(m.colors.is_none());
    assert_eq!(m.positions[3], [1.0, 1.0, 0.0]);
    assert_eq!(r.colors, None);
    assert_eq!(
        r.warnings,
        [format!("byte {}: property `green` of vertex 3 is NaN, not a number from 0 to 1: the colours are dropped", header + 3 * 36 + 16)]
    );

    let (m, r) = ok(
        "pair.ply",
        &ply_pair(
            [0.5; 3],
            [0., f32::INFINITY, 1.],
            [1., 1., 0.],
            &[&[0, 1, 3], &[0, 3, 2]],
        ),
    );
    assert!(m.colors.is_some());
    assert_eq!(r.normals, None);
    assert_eq!(
        r.warnings,
        [format!(
            "byte {}: property `ny` of vertex 3 is inf: the normals are dropped",
            header + 3 * 36 + 28
        )]
    );

    // One 2-vertex face among good ones: dropped and counted.
    let (m, r) = ok(
        "pair.ply",
        &ply_pair(
            [0.5; 3],
            [0., 0., 1.],
            [1., 1., 0.],
            &[&[0, 1, 3], &[1, 3], &[0, 3, 2]],
        ),
    );
    assert_eq!(m.triangles, vec![[0, 1, 3], [0, 3, 2]]);
    assert_eq!((r.file_faces, r.dropped_faces), (3, 1));
    assert_eq!(
        r.warnings,
        [format!(
            "byte {}: face 1 has 2 vertices (a face needs 3 or more): dropped",
            header + 4 * 36 + 13
        )]
    );

    // Only some colour channels.
    let s = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
             property uchar red\nproperty uchar blue\nend_header\n0 0 0 1 2\n";
    let (m, r) = ok("two.ply", s.as_bytes());
    assert!(m.colors.is_none());
    assert_eq!(
        r.warnings,
        ["line 3: the vertex element has only red, blue of `red`, `green`, `blue`: the colours are dropped"]
    );
}

#[test]
fn ply_broken_positions_or_topology_are_refused_where_they_break() {
    let faces: &[&[i32]] = &[&[0, 1, 3], &[0, 3, 2]];
    let good = ply_pair([0.5; 3], [0., 0., 1.], [1., 1., 0.], faces);
    let header = good.len() - 4 * 36 - 2 * 13;
    assert_eq!(
        refused("pair.ply", &ply_pair([0.5; 3], [0., 0., 1.], [1., f32::NAN, 0.], faces)),
        format!("/scans/pair.ply: byte {}: expected a finite property `y` of vertex 3, found NaN (NaN and infinite positions are not allowed; fix or remove the vertex)", header + 3 * 36 + 4)
    );
    assert_eq!(
        refused("pair.ply", &ply_pair([0.5; 3], [0., 0., 1.], [1., 1., 0.], &[&[0, 1, 3], &[0, 4, 2]])),
        format!("/scans/pair.ply: byte {}: expected vertex indices from 0 to 3 in property `vertex_indices` of face 1, found index 4 (the face refers to a vertex that does not exist)", header + 4 * 36 + 13 + 5)
    );
    assert_eq!(
        refused("pair.ply", &good[..good.len() - 3]),
        format!("/scans/pair.ply: byte {}: expected 3 list items for property `vertex_indices` of face 1, found only 2 values before the end of the file (the file is truncated or does not match its header)", header + 4 * 36 + 14)
    );
}

// --------------------------------------------------------------------- OBJ

#[test]
fn obj_continuations_polygons_relative_indices_and_groups() {
    let s = "# a cube, written the long way\nmtllib\ng bottom\n\
             v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
             f 1 4 3 \\\n  2\n\
             o top\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv \\\n0 1 1\n\
             f -4 -3 -2 -1\ng sides\ns 1\nf 1 2 6 5\nf 2/ 3 7 6\nf 3 4 8 7\nf 4 1 5 8\nl 1 2\n";
    let (m, r) = ok("cube.obj", s.as_bytes());
    assert_eq!(m.positions, CUBE_V.to_vec());
    assert_eq!(m.triangles, cube_triangles());
    assert_eq!((r.file_vertices, r.file_faces, r.polygons), (8, 6, 6));
    assert_eq!(r.ignored, ["1 lines (`l`)"]);
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    robust("cube.obj", s.as_bytes());
}

#[test]
fn obj_references_to_missing_lists_are_dropped_with_a_warning() {
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let (m, r) = ok("t.obj", format!("{tri}f 1/1 2/2 3/3\n").as_bytes());
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!(r.texture_coordinates, None);
    assert_eq!(r.warnings, ["line 4: the corner `1/1` refers to a texture coordinate, but the file has no `vt` lines: the texture coordinates are dropped"]);

    let (_, r) = ok("t.obj", format!("{tri}f 1//1 2//2 3//3\n").as_bytes());
    assert_eq!(r.warnings, ["line 4: the corner `1//1` refers to a normal, but the file has no `vn` lines: the normals are dropped"]);

    let (_, r) = ok(
        "t.obj",
        format!("{tri}vt 0 0\nvn 0 0 1\nf 1/1/1 2/2/1 3/1/1\n").as_bytes(),
    );
    assert_eq!(r.warnings, ["line 6: expected a texture coordinate index from 1 to 1, found texture coordinate index `2`: the texture coordinates are dropped"]);

    let (_, r) = ok(
        "t.obj",
        format!("{tri}vt 0 nan\nf 1/1 2/1 3/1\n").as_bytes(),
    );
    assert_eq!(r.warnings, ["line 4: texture coordinate 1 is `0 nan`, not `vt u [v [w]]` with finite numbers: the texture coordinates are dropped"]);

    let (_, r) = ok(
        "t.obj",
        format!("{tri}vn 0 0\nf 1//1 2//1 3//1\n").as_bytes(),
    );
    assert_eq!(r.warnings, ["line 4: normal 1 is `0 0`, not `vn x y z` with finite numbers: the normals are dropped"]);
}

#[test]
fn obj_broken_colours_and_short_faces_are_dropped_with_a_warning() {
    let (m, r) = ok(
        "c.obj",
        b"v 0 0 0 1 0 0\nv 1 0 0 nan 0 0\nv 0 1 0 0 0 1\nf 1 2 3\n",
    );
    assert!(m.colors.is_none());
    assert_eq!(m.positions[1], [1.0, 0.0, 0.0]);
    assert_eq!(r.warnings, ["line 2: the colour of vertex 1 has `nan`, not a number from 0 to 1 (or 0 to 255): the vertex colours are dropped"]);

    let (m, r) = ok("c.obj", b"v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0 0 0 1\nf 1 2 3\n");
    assert!(m.colors.is_none());
    assert_eq!(r.warnings, ["line 2: vertex 1 has no colour, but the `v` line 1 and those after it have: the vertex colours are dropped"]);

    let (m, r) = ok("s.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\nf 1 2 3\nf 3\n");
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!((r.file_faces, r.dropped_faces), (3, 2));
    assert_eq!(
        r.warnings,
        ["line 4: face 0 has 2 vertices (a face needs 3 or more): dropped (and 1 more like it)"]
    );
}

#[test]
fn obj_material_library_and_texture() {
    let dir = common::tempdir("readers-mtl");
    image::RgbImage::from_pixel(2, 2, image::Rgb([255, 0, 0]))
        .save(dir.join("skin.png"))
        .unwrap();
    std::fs::write(dir.join("face.mtl"), "newmtl skin\nmap_Kd skin.png\n").unwrap();
    let obj = "mtllib face.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl skin\nf 1/1 2/2 3/3\n";
    std::fs::write(dir.join("face.obj"), obj).unwrap();
    let (m, r) =
        io::read_mesh_with_report(&dir.join("face.obj"), None, &Default::default()).unwrap();
    assert_eq!(m.colors.unwrap(), vec![[1.0, 0.0, 0.0]; 3]);
    assert_eq!(
        r.colors.as_deref(),
        Some("sampled from the texture at the face corners' `vt`")
    );
    assert_eq!(r.textures, [dir.join("skin.png").display().to_string()]);
    std::fs::remove_file(dir.join("skin.png")).unwrap();
    let (m, r) =
        io::read_mesh_with_report(&dir.join("face.obj"), None, &Default::default()).unwrap();
    assert!(m.colors.is_none());
    assert_eq!(
        r.warnings,
        [format!(
            "texture {} of material `skin` not found: the mesh has no texture colours from it",
            dir.join("skin.png").display()
        )]
    );
}

#[test]
fn obj_broken_positions_or_topology_are_refused_where_they_break() {
    assert_eq!(
        refused("t.obj", b"v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n"),
        "/scans/t.obj: line 2: expected y as a finite number, found `nan` (not finite) (NaN and infinite values are not allowed; fix or remove the vertex)"
    );
    assert_eq!(
        refused("t.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"),
        "/scans/t.obj: line 4: expected a vertex index from 1 to 3, found vertex index `4` (the face refers to an element that does not exist)"
    );
    assert_eq!(
        refused("t.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2"),
        "/scans/t.obj: line 4: expected a face with at least 3 vertices, found 2 vertices: `f 1 2` (the file ends in the middle of this line: it is truncated)"
    );
}

// --------------------------------------------------------------------- OFF

/// The cube as OFF text with the given keyword line and vertex suffix.
fn cube_off(
    keyword: &str,
    counts_on_keyword: bool,
    vertex_extra: &dyn Fn(usize) -> String,
) -> String {
    let mut s = String::from("# a cube\n");
    if counts_on_keyword {
        s.push_str(&format!("{keyword} 8 6 12 # counts here\n"));
    } else {
        s.push_str(&format!("{keyword}\n# counts next\n8 6 12\n"));
    }
    for (i, p) in CUBE_V.iter().enumerate() {
        s.push_str(&format!(
            "{} {} {}{} # vertex {i}\n",
            p[0],
            p[1],
            p[2],
            vertex_extra(i)
        ));
        if i == 3 {
            s.push_str("\n   # half way\n");
        }
    }
    for q in CUBE_F {
        s.push_str(&format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]));
    }
    s.push_str("# the end\n");
    s
}

#[test]
fn off_variants_and_counts_on_the_keyword_line() {
    let none = |_: usize| String::new();
    let colour = |i: usize| format!(" {} 128 0 255", i * 30);
    let normal = |_: usize| " 0 0 1".to_string();
    let st = |i: usize| format!(" {} 0.5", i as f64 / 8.0);
    let cn = |i: usize| format!("{}{}", normal(i), colour(i));
    let cnst = |i: usize| format!("{}{}{}", normal(i), colour(i), st(i));
    type VertexExtra<'a> = &'a dyn Fn(usize) -> String;
    let cases: Vec<(&str, VertexExtra, [bool; 3])> = vec![
        ("OFF", &none, [false, false, false]),
        ("COFF", &colour, [true, false, false]),
        ("NOFF", &normal, [false, true, false]),
        ("CNOFF", &cn, [true, true, false]),
        ("STOFF", &st, [false, false, true]),
        ("STCNOFF", &cnst, [true, true, true]),
        ("4OFF", &|_| " 1".to_string(), [false, false, false]),
    ];
    for (kw, extra, [c, n, t]) in cases {
        for on_line in [false, true] {
            let s = cube_off(kw, on_line, extra);
            let (m, r) = ok("cube.off", s.as_bytes());
            assert_eq!(m.positions, CUBE_V.to_vec(), "{kw}");
            assert_eq!(m.triangles, cube_triangles(), "{kw}");
            assert_eq!(r.variant, kw);
            assert_eq!((r.polygons, r.dropped_faces), (6, 0), "{kw}");
            assert_eq!(m.colors.is_some(), c, "{kw}");
            assert_eq!(r.normals.is_some(), n, "{kw}");
            assert_eq!(r.texture_coordinates.is_some(), t, "{kw}");
            assert!(r.warnings.is_empty(), "{kw}: {:?}", r.warnings);
            if c {
                assert_eq!(m.colors.unwrap()[2], [60.0 / 255.0, 128.0 / 255.0, 0.0]);
            }
        }
    }
    robust("cube.off", cube_off("CNOFF", true, &cn).as_bytes());
    // Keyword and counts glued together, as some exporters write them.
    let s = cube_off("OFF", true, &none).replace("OFF 8 6 12", "OFF8 6 12");
    let (m, r) = ok("cube.off", s.as_bytes());
    assert_eq!(
        (m.n_vertices(), m.n_triangles(), r.variant.as_str()),
        (8, 12, "OFF")
    );
    // nOFF gives the dimension first; 4OFF divides by w.
    let s = "nOFF\n3\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    assert_eq!(ok("n.off", s.as_bytes()).0.n_triangles(), 1);
    let (m, _) = ok("w.off", b"4OFF 3 1 0\n0 0 0 2\n2 0 0 2\n0 4 0 2\n3 0 1 2\n");
    assert_eq!(m.positions, vec![[0., 0., 0.], [1., 0., 0.], [0., 2., 0.]]);
}

#[test]
fn off_broken_optional_data_is_dropped_with_a_warning() {
    let tri = |v1: &str, faces: &str| {
        format!("CNOFF\n3 2 0\n0 0 0 0 0 1 255 0 0\n{v1}\n0 1 0 0 0 1 0 0 255\n{faces}")
    };
    // `nan` does not count in deciding between 0-255 and 0-1.
    let (m, r) = ok(
        "t.off",
        tri("1 0 0 0 0 1 nan 255 0", "3 0 1 2\n3 0 2 1\n").as_bytes(),
    );
    assert!(m.colors.is_none());
    assert_eq!(m.positions[1], [1.0, 0.0, 0.0]);
    assert_eq!(r.warnings, ["line 4: the colour of vertex 1 has `nan`, not a number from 0 to 255: the vertex colours are dropped"]);
    let s = "COFF\n3 1 0\n0 0 0 1 0 0\n1 0 0 0.5 1 0\n0 1 0 0 0 2\n3 0 1 2\n";
    let (m, r) = ok("t.off", s.as_bytes());
    assert!(m.colors.is_none());
    assert_eq!(r.warnings, ["line 5: the colour of vertex 2 has `2`, not a number from 0 to 1 (the file has non-integer colours, so all are read as 0-1 floats): the vertex colours are dropped"]);
    let (m, r) = ok(
        "t.off",
        tri("1 0 0 0 0 1 300 255 0", "3 0 1 2\n3 0 2 1\n").as_bytes(),
    );
    assert!(m.colors.is_none());
    assert_eq!(r.warnings, ["line 4: the colour of vertex 1 has `300`, not a number from 0 to 255: the vertex colours are dropped"]);
    let (m, r) = ok(
        "t.off",
        tri("1 0 0 0 nan 1 0 255 0", "3 0 1 2\n3 0 2 1\n").as_bytes(),
    );
    assert!(m.colors.is_some());
    assert_eq!(r.warnings, ["line 4: the normal of vertex 1 is `0 nan 1`, not three finite numbers: the file's normals are dropped"]);
    let (m, r) = ok(
        "t.off",
        tri("1 0 0 0 0 1 0 255 0", "2 0 1\n3 0 1 2\n").as_bytes(),
    );
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!((r.file_faces, r.dropped_faces), (2, 1));
    assert_eq!(
        r.warnings,
        ["line 6: face 0 has 2 vertices (a face needs 3 or more): dropped"]
    );
    let (_, r) = ok(
        "t.off",
        tri("1 0 0 0 0 1 0 255 0", "3 0 1 2 x y z\n3 0 2 1 1 0 0\n").as_bytes(),
    );
    assert_eq!(r.ignored, ["face colours"]);
    assert_eq!(r.warnings, ["line 6: the colour of face 0 is `x y z`, not numbers: ignored (face colours are not kept)"]);
}

#[test]
fn off_broken_positions_or_topology_are_refused_where_they_break() {
    assert_eq!(
        refused("t.off", b"OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n"),
        "/scans/t.off: line 4: expected y as a finite number, found `nan` (not finite) (NaN and infinite values are not allowed; fix or remove the vertex)"
    );
    assert_eq!(
        refused("t.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
        "/scans/t.off: line 6: expected 0-based vertex indices below 3, found index `3` (the face refers to a vertex that does not exist)"
    );
    assert_eq!(
        refused("t.off", b"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
        "/scans/t.off: line 7: expected face 2 of 2, found end of file (the counts on line 2 say 2 faces; the file is truncated or they are wrong)"
    );
    assert_eq!(
        refused("t.off", b"OFF BINARY\n\x00\x00\x00\x03"),
        "/scans/t.off: line 1: expected a text OFF file, found `OFF BINARY` (binary OFF is not read; convert the file to text OFF or PLY (e.g. with MeshLab))"
    );
}

// --------------------------------------------------------------------- STL

/// The cube as an STL mesh (the corners repeated per facet).
fn cube() -> Mesh {
    Mesh::new(CUBE_V.to_vec(), cube_triangles())
}

#[test]
fn stl_ascii_and_binary_merge_equal_corners_in_first_occurrence_order() {
    // The cube's first corner is vertex 0, its first facet (0, 3, 2): the
    // merged vertices come in the order 0, 3, 2, 1, 4, 5, 6, 7.
    let order = [0usize, 3, 2, 1, 4, 5, 6, 7];
    let renum = |v: u32| order.iter().position(|&o| o == v as usize).unwrap() as u32;
    for (name, bytes, variant) in [
        ("cube.stl", io::stl::to_bytes(&cube()), "STL binary"),
        ("cube.stl", io::stl::to_ascii(&cube(), "cube"), "STL ascii"),
    ] {
        let (m, r) = ok(name, &bytes);
        assert_eq!(
            m.positions,
            order.iter().map(|&i| CUBE_V[i]).collect::<Vec<_>>(),
            "{variant}"
        );
        assert_eq!(
            m.triangles,
            cube_triangles()
                .iter()
                .map(|t| t.map(renum))
                .collect::<Vec<_>>()
        );
        assert_eq!(r.variant, variant);
        assert_eq!(
            (r.file_vertices, r.file_faces, r.merged_vertices),
            (36, 12, 28)
        );
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        robust(name, &bytes);
    }
    // The same twice: the same bytes in, the same mesh out.
    let b = io::stl::to_bytes(&cube());
    assert_eq!(ok("a.stl", &b).0, ok("b.STL", &b).0);
    assert_eq!(Format::from_path(Path::new("x.STL")), Some(Format::Stl));
    assert_eq!(
        serde_json::from_str::<Format>("\"stl\"").unwrap(),
        Format::Stl
    );
}

#[test]
fn stl_broken_optional_data_is_dropped_with_a_warning() {
    let mut b = io::stl::to_bytes(&cube());
    b[84 + 50 + 4..84 + 50 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    let (m, r) = ok("cube.stl", &b);
    assert_eq!(m.n_triangles(), 12);
    assert_eq!(r.normals, None);
    assert_eq!(r.warnings, ["byte 134: the normal of facet 1 is (0, NaN, -1), not finite: the file's normals are dropped"]);
    let s = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n\
             facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
    let (m, r) = ok("t.stl", s.as_bytes());
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!((r.file_faces, r.dropped_faces), (2, 1));
    assert_eq!(
        r.warnings,
        ["line 2: facet 0 has 2 corners (a facet needs 3 or more): dropped"]
    );
}

#[test]
fn stl_broken_positions_or_truncation_are_refused_where_they_break() {
    let b = io::stl::to_bytes(&cube());
    assert_eq!(
        refused("cube.stl", &b[..b.len() - 10]),
        "/scans/cube.stl: byte 634: expected 12 facets of 50 bytes after the 84-byte header, 684 bytes in all, found 674 bytes, which hold 11 whole facets (the file is truncated, or the count at byte 80 is wrong)"
    );
    let mut nan = b.clone();
    nan[84 + 12 + 4..84 + 12 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(
        refused("cube.stl", &nan),
        "/scans/cube.stl: byte 100: expected a finite coordinate of corner 1 of facet 0, found NaN (NaN and infinite positions are not allowed; fix or remove the facet)"
    );
    let a = io::stl::to_ascii(&cube(), "cube");
    let cut = std::str::from_utf8(&a).unwrap().find("endfacet").unwrap();
    assert_eq!(
        refused("cube.stl", &a[..cut]),
        "/scans/cube.stl: line 9: expected `endfacet`, found end of file (the file is truncated (every solid ends with `endsolid`))"
    );
}

// -------------------------------------------------------------------- BJUT

#[test]
fn bjut_broken_colours_and_short_faces_are_dropped_with_a_warning() {
    let s = "Vertices 3\n0 0 0\n1 0 0\n0 1 0\nTexture 3\n255 0 0\nnan 0 0\n0 0 255\nFaces 2\n0 1\n0 1 2\n";
    let (m, r) = ok("f.txt", s.as_bytes());
    assert!(m.colors.is_none());
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
    assert_eq!(
        r.warnings,
        [
            "line 7: the colour of vertex 1 has `nan`, not an integer from 0 to 255: the Texture section is dropped (the mesh has no colours)",
            "line 10: face 0 has 2 vertex indices (a triangle needs 3): dropped"
        ]
    );
    assert_eq!(
        refused("f.txt", b"Vertices 3\n0 0 0\n1 0 0\n0 1 0\nFaces 1\n0 1"),
        "/scans/f.txt: line 6: expected 3 vertex indices `i j k`, found 2 fields: `0 1` (the file ends in the middle of this line: it is truncated)"
    );
    robust("f.txt", &io::bjut::to_bytes(&cube()));
}

// ------------------------------------------------------- info, build, detect

fn exe(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn info_says_what_was_read_and_what_was_dropped_and_refuses_a_broken_file() {
    let dir = common::tempdir("readers-info");
    // A cube in cm with vertex colours, one of them NaN, a 2-vertex face
    // and a line element.
    let mut s = String::new();
    for (i, p) in CUBE_V.iter().enumerate() {
        let c = if i == 5 {
            "nan".to_string()
        } else {
            format!("{}", i as f64 / 8.0)
        };
        s.push_str(&format!("v {} {} {} {c} 0.5 1\n", p[0], p[1], p[2] * 2.0));
    }
    for q in CUBE_F {
        s.push_str(&format!(
            "f {} {} {} {}\n",
            q[0] + 1,
            q[1] + 1,
            q[2] + 1,
            q[3] + 1
        ));
    }
    s.push_str("f 1 2\nl 1 2\n");
    let scan = dir.join("cube.obj");
    std::fs::write(&scan, &s).unwrap();
    let o = exe(&[
        OsStr::new("info"),
        scan.as_os_str(),
        OsStr::new("--units"),
        OsStr::new("cm"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        format!(
            "{}: OBJ\n\
             \x20 vertices   8\n\
             \x20 triangles  12 from 7 faces (6 polygons triangulated, 1 faces dropped)\n\
             \x20 colours    none\n\
             \x20 normals    none\n\
             \x20 texture    coordinates none; images none\n\
             \x20 bounds     x 0 to 1, y 0 to 1, z 0 to 2; size 1 x 1 x 2 (file units)\n\
             \x20 in mm      x 0 to 10, y 0 to 10, z 0 to 20; size 10 x 10 x 20 (--units cm)\n\
             \x20 ignored    1 lines (`l`)\n\
             \x20 dropped    2 warning(s):\n\
             \x20   line 6: the colour of vertex 5 has `nan`, not a number from 0 to 1 (or 0 to 255): the vertex colours are dropped\n\
             \x20   line 15: face 6 has 2 vertices (a face needs 3 or more): dropped\n",
            scan.display()
        )
    );
    let o = exe(&[OsStr::new("info"), scan.as_os_str(), OsStr::new("--json")]);
    assert!(o.status.success());
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["format"], "obj");
    assert_eq!(j["variant"], "OBJ");
    assert_eq!(
        (j["vertices"].as_u64(), j["triangles"].as_u64()),
        (Some(8), Some(12))
    );
    assert_eq!(j["dropped_faces"], 1);
    assert_eq!(j["colors"], serde_json::Value::Null);
    assert_eq!(j["bounds"]["size"], serde_json::json!([1.0, 1.0, 2.0]));
    assert_eq!(j["bounds_mm"], serde_json::Value::Null);
    assert_eq!(j["warnings"].as_array().unwrap().len(), 2);

    // A NaN position refuses the file: the error, exit 1, nothing on stdout.
    std::fs::write(&scan, s.replacen("v 1 0 0", "v 1 nan 0", 1)).unwrap();
    let o = exe(&[OsStr::new("info"), scan.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(o.stdout.is_empty());
    assert_eq!(
        String::from_utf8(o.stderr).unwrap(),
        format!("error: {}: line 2: expected y as a finite number, found `nan` (not finite) (NaN and infinite values are not allowed; fix or remove the vertex)\n", scan.display())
    );
}

#[test]
fn a_build_names_what_the_reader_dropped_in_the_face_row() {
    use arrow::array::{Array, StringArray};
    let dir = common::tempdir("readers-build");
    let scans = dir.join("scans");
    let opts = facecorpus::synth::SynthOptions {
        faces: 2,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 5,
        ..Default::default()
    };
    facecorpus::synth::write_dataset(&scans, &opts).unwrap();
    // One colour value of face 1 made NaN: its colours are dropped, the
    // face is still registered.
    let f = scans.join("face_001.txt");
    let text = std::fs::read_to_string(&f).unwrap();
    let t = text.lines().position(|l| l.starts_with("Texture")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[t + 3] = "nan 128 128".into();
    std::fs::write(&f, lines.join("\n") + "\n").unwrap();
    let recipe = dir.join("recipe.toml");
    std::fs::write(
        &recipe,
        "[corpus]\nname = \"t\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\n\n\
         [reference]\nmesh = \"scans/reference.off\"\n\n[landmarks]\nsource = \"file\"\n",
    )
    .unwrap();
    let plan = facecorpus::recipe::Plan::load(&recipe).unwrap();
    let s = facecorpus::pipeline::build(
        &plan,
        &facecorpus::pipeline::BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.faces_ok, 2, "{:?}", s.rejected);
    let warning = format!(
        "line {}: the colour of vertex 2 has `nan`, not an integer from 0 to 255: the Texture section is dropped (the mesh has no colours)",
        t + 4
    );
    assert_eq!(
        s.read_warnings,
        [("face_001".to_string(), vec![warning.clone()])]
    );
    let file = std::fs::File::open(dir.join("out/faces.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut rows = Vec::new();
    for b in reader {
        let b = b.unwrap();
        let c = b.column_by_name("read_warnings").unwrap();
        let c = c.as_any().downcast_ref::<StringArray>().unwrap();
        rows.extend((0..c.len()).map(|i| (!c.is_null(i)).then(|| c.value(i).to_string())));
    }
    assert_eq!(rows, [None, Some(warning.clone())]);

    // `detect` says it too, on the console and in its report.
    let out = dir.join("face_001.found.json");
    let report = dir.join("face_001.report.json");
    let o = exe(&[
        OsStr::new("detect"),
        f.as_os_str(),
        OsStr::new("--out"),
        out.as_os_str(),
        OsStr::new("--report"),
        report.as_os_str(),
    ]);
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("warning: {}: {warning}\n", f.display())),
        "{err}"
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["read"]["warnings"], serde_json::json!([warning]));
}

// ------------------------------------------------------------ fuzz seeds

/// A small landmark model (4 synthetic faces of 3,000 vertices, 2 hidden
/// units, 2 epochs, no cross-validation): the seed of the fuzz target
/// `model`.
fn tiny_model_bytes() -> Vec<u8> {
    use facecorpus::geometry::features::local_features;
    use facecorpus::landmarks::trained::{train, TrainParams, TrainingFace};
    let opts = facecorpus::synth::SynthOptions {
        faces: 4,
        scan_vertices: 3_000,
        reference_vertices: 1_000,
        seed: 3,
        ..Default::default()
    };
    let (reference, reference_landmarks) = facecorpus::synth::reference(&opts);
    let faces: Vec<_> = (0..opts.faces)
        .map(|k| {
            let f = facecorpus::synth::generate_face(k, &opts).unwrap();
            let features = local_features(&f.scan, &Default::default()).unwrap();
            (facecorpus::synth::face_name(k), f, features)
        })
        .collect();
    let tf: Vec<TrainingFace> = faces
        .iter()
        .map(|(id, f, features)| TrainingFace {
            id,
            mesh: &f.scan,
            features,
            landmarks: &f.landmarks,
            control: None,
        })
        .collect();
    let mut p = TrainParams {
        cv_folds: 0,
        train_both: false,
        cluster_size: 10,
        ..TrainParams::default()
    };
    p.mlp.hidden = vec![2];
    p.mlp.epochs = 2;
    let (model, _) = train(&reference, &reference_landmarks, &tf, &p).unwrap();
    model.to_bytes().unwrap()
}

/// The committed seed: `fuzz/corpus/model/tiny.json`.
fn model_seed_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/model/tiny.json")
}

/// Writes the fuzz target `model`'s seed (run by hand when the model
/// format changes: `cargo test --release --test readers fuzz_model_seed --
/// --ignored`).
#[test]
#[ignore]
fn fuzz_model_seed() {
    let p = model_seed_path();
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, tiny_model_bytes()).unwrap();
}

/// The committed seed still reads as a model, and is the one
/// [`fuzz_model_seed`] makes (so the fuzzer starts from a valid file).
#[test]
fn fuzz_model_seed_is_a_model_of_this_version() {
    let p = model_seed_path();
    let m = facecorpus::landmarks::trained::TrainedModel::load(&p).unwrap_or_else(|e| {
        panic!("{e}: run `cargo test --release --test readers fuzz_model_seed -- --ignored`")
    });
    assert_eq!(m.to_bytes().unwrap(), std::fs::read(&p).unwrap());
}
