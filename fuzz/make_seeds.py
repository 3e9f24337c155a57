#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets (fuzz/corpus/<target>/):
small meshes, landmark files and recipes made here, one per variant each
reader knows. Run from fuzz/: `python3 make_seeds.py`. The model seed
(corpus/model/) is written by the test `fuzz_model_seed` instead (see
fuzz/README.md)."""
import os
import struct

CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_Q = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
CUBE_T = [t for q in CUBE_Q for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]


def write(target, name, data):
    d = os.path.join("corpus", target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def vlines(extra=lambda i: ""):
    return "".join(f"{x} {y} {z}{extra(i)}\n" for i, (x, y, z) in enumerate(CUBE_V))


# BJUT text
tri = "".join(f"{a} {b} {c}\n" for a, b, c in CUBE_T)
write("bjut", "cube.txt", f"# facecorpus BJUT-3D text export\nVertices 8\n{vlines()}Faces 12\n{tri}")
rgb = "".join(f"{i * 30} 128 {255 - i}\n" for i in range(8))
write("bjut", "cube_texture.txt", f"scanned somewhere\n\nVertices 8\n{vlines()}Texture 8\n{rgb}Faces 12\n{tri}\n")
frgb = "".join(f"{i / 8} 0.5 1.0\n" for i in range(8))
tri1 = "".join(f"{a + 1}\t{b + 1} {c + 1}\r\n" for a, b, c in CUBE_T)
write("bjut", "cube_float_one_based.txt", f"Vertices 8\n{vlines()}Texture 8\n{frgb}Faces 12\n{tri1}")
write("bjut", "short_face.txt", "Vertices 3\n0 0 0\n1 0 0\n0 1 0\nTexture 3\n255 0 0\nnan 0 0\n0 0 255\nFaces 2\n0 1\n0 1 2\n")

# OFF
quads = "".join(f"4 {a} {b} {c} {d}\n" for a, b, c, d in CUBE_Q)
write("off", "cube.off", f"OFF\n# a cube\n8 6 12\n{vlines()}{quads}")
write("off", "cube_counts_on_keyword.off", f"OFF 8 6 12\n{vlines()}{quads}")
write("off", "cube_glued.off", f"OFF8 6 12\n{vlines()}{quads}")
write("off", "coff.off", f"COFF\n8 6 0\n{vlines(lambda i: f' {i * 30} 128 0 255')}{quads}")
write("off", "noff.off", f"NOFF\n8 6 0\n{vlines(lambda i: ' 0 0 1')}{quads}")
write("off", "cnoff_float.off", f"CNOFF 8 6 0\n{vlines(lambda i: f' 0 0 1 {i / 8} 0.5 1 1')}{quads}")
write("off", "stoff.off", f"STOFF\n8 6 0\n{vlines(lambda i: f' {i / 8} 0.5')}{quads}")
write("off", "4off.off", "4OFF 3 1 0\n0 0 0 2\n2 0 0 2\n0 4 0 2\n3 0 1 2\n")
write("off", "noff_dim.off", "nOFF\n3\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 255 0 0\n")
write("off", "short_face.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n3 0 1 2\n")

# OBJ
fq = "".join(f"f {a + 1} {b + 1} {c + 1} {d + 1}\n" for a, b, c, d in CUBE_Q)
write("obj", "cube.obj", f"# cube\n{''.join(f'v {x} {y} {z}' + chr(10) for x, y, z in CUBE_V)}{fq}")
write("obj", "continuation.obj",
      "mtllib\ng bottom\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 4 3 \\\n  2\no top\nv 0 0 1\nv 1 0 1\n"
      "v 1 1 1\nv \\\n0 1 1\nf -4 -3 -2 -1\ng sides\ns 1\nf 1 2 6 5\nf 2/ 3 7 6\nf 3 4 8 7\nf 4 1 5 8\nl 1 2\n")
write("obj", "vt_vn.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n"
      "usemtl skin\nf 1/1/1 2/2/1 3/3/1\nf 1//1 3//1 2//1\n")
write("obj", "missing_vt.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/2 3/3\n")
write("obj", "colours.obj", "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 255\nf 1 2 3\nf 1 2\n")
write("obj", "mtllib.obj", "mtllib face.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
      "usemtl skin\nf 1/1 2/2 3/3\n")

# PLY
def ply_header(fmt, nv, vprops, nf, fprops, extra=""):
    return (f"ply\nformat {fmt} 1.0\ncomment made by make_seeds.py\nobj_info a cube\n{extra}"
            f"element vertex {nv}\n{vprops}element face {nf}\n{fprops}end_header\n")

VP = ("property float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\n"
      "property float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property uchar alpha\n")
FP_MESHLAB = "property list uchar int vertex_indices\nproperty list uchar float texcoord\nproperty int flags\n"


def meshlab(fmt):
    b = ply_header(fmt, 8, VP, 6, FP_MESHLAB).encode()
    e = ">" if fmt == "binary_big_endian" else "<"
    for i, p in enumerate(CUBE_V):
        n = [c - 0.5 for c in p]
        c = (i * 30, 200, 7, 255)
        if fmt == "ascii":
            b += (" ".join(str(x) for x in list(p) + n + list(c)) + "\n").encode()
        else:
            b += struct.pack(e + "6f4B", *p, *n, *c)
    for q in CUBE_Q:
        uv = [k / 8 for k in range(8)]
        if fmt == "ascii":
            b += (f"4 {' '.join(map(str, q))} 8 {' '.join(map(str, uv))} 0\n").encode()
        else:
            b += struct.pack(e + "B4iB8fi", 4, *q, 8, *uv, 0)
    return b


write("ply_ascii", "meshlab.ply", meshlab("ascii"))
# Face lines whose values after the indices do not match the header (as VCG wrote them).
write("ply_ascii", "face_line_mismatch.ply",
      ply_header("ascii", 3, "property float x\nproperty float y\nproperty float z\n", 2,
                 "property list uchar int vertex_indices\nproperty list uchar float texcoord\n"
                 "property uchar red\n")
      + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2 6 0 0 1 0 0 1 9 1 1 1 1 1 1 1 1 1\n3 0 2 1 6 0 0 0 1 1 0\n")
write("ply_ascii", "any_order.ply",
      "ply\nformat ascii 1.0\ncomment TextureFile skin.png\nelement material 1\n"
      "property list uchar uchar name\nelement vertex 3\nproperty double diffuse_blue\n"
      "property double z\nproperty uint id\nproperty double y\nproperty double diffuse_red\n"
      "property double x\nproperty double diffuse_green\nproperty float u\nproperty float v\n"
      "element face 1\nproperty uchar flags\nproperty list uint uint vertex_index\n"
      "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n"
      "3 1 2 3\n0.25 3 7 2 1 1 0.5 0 0\n0 -0.0 8 1e-3 0 5.5 1 1 0\n1 0.1 9 0 0 0 0 0 1\n9 3 2 1 0\n0 1\n")
write("ply_ascii", "tristrips.ply",
      "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
      "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n1 1 0\n2 1 0\n8 0 1 2 3 -1 1 3 4\n")
write("ply_ascii", "short_face.ply",
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar blue\nelement face 2\nproperty list uchar int vertex_indices\n"
      "end_header\n0 0 0 1 2\n1 0 0 3 4\n0 1 0 5 6\n2 0 1\n3 0 1 2\n")

# ply_binary: first byte even = whole file, odd = body after fixed header (see the target).
write("ply_binary", "meshlab_le.ply", b"\x00" + meshlab("binary_little_endian"))
write("ply_binary", "meshlab_be.ply", b"\x00" + meshlab("binary_big_endian"))
quad4 = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
body0 = b"".join(struct.pack("<6f4B", *p, 0, 0, 1, 10 * i, 20, 30, 255) for i, p in enumerate(quad4))
body0 += b"".join(struct.pack("<B3iB6fi", 3, *t, 6, *[k / 6 for k in range(6)], 0) for t in ((0, 1, 2), (0, 2, 3)))
write("ply_binary", "header0_body", b"\x01" + body0)
body1 = b"".join(struct.pack("<3d3f", *p, 0.5, 0.25, 1.0) for p in quad4)
body1 += b"".join(struct.pack("<I3I", 3, *t) for t in ((0, 1, 2), (0, 2, 3)))
write("ply_binary", "header1_body", b"\x03" + body1)
body2 = b"".join(struct.pack(">3h", *p) for p in quad4) + struct.pack(">i5i", 5, 0, 1, 3, 2, -1)
write("ply_binary", "header2_body", b"\x05" + body2)

# STL
def normal(a, b, c):
    u = [b[k] - a[k] for k in range(3)]
    v = [c[k] - a[k] for k in range(3)]
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


stl = bytearray(b"binary STL made by make_seeds.py".ljust(80, b" ")) + struct.pack("<I", len(CUBE_T))
asc = "solid cube\n"
for t in CUBE_T:
    p = [CUBE_V[i] for i in t]
    n = normal(*p)
    stl += struct.pack("<12fH", *n, *p[0], *p[1], *p[2], 0)
    asc += f"  facet normal {n[0]} {n[1]} {n[2]}\n    outer loop\n"
    asc += "".join(f"      vertex {x} {y} {z}\n" for x, y, z in p)
    asc += "    endloop\n  endfacet\n"
asc += "endsolid cube\n"
write("stl", "cube_binary.stl", bytes(stl))
write("stl", "cube_ascii.stl", asc)
write("stl", "two_corners.stl",
      "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n"
      "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n")

# Landmark files
write("landmarks", "mm.json", '{\n  "units": "mm",\n  "landmarks": {\n    "pronasal": [1.9291, 18.14, 53.572],\n'
      '    "cheilion_right": [-20.791, -21.728, 35.697]\n  }\n}\n')
write("landmarks", "all.json", '{"units": "cm", "source": "x", "approximate": ["nasion"], "landmarks": {'
      + ", ".join(f'"{n}": [{i}, {-i}, 1e-3]' for i, n in enumerate(
          ["forehead_top", "nasion", "pronasal", "subnasal", "cheilion_right", "cheilion_left", "pogonion",
           "cervical_right", "cervical_left", "cervical_center", "exocanthion_right", "endocanthion_right",
           "endocanthion_left", "exocanthion_left", "alare_right", "alare_left"])) + "}}")
write("landmarks", "empty.json", '{"units": "m", "landmarks": {}}')

# Recipes: the repository's own (small) ones are seeds as they are.
for name in ["demo.toml", "bjut.toml", "synth150.toml", "demo.release.toml"]:
    with open(os.path.join("..", "recipes", name), "rb") as f:
        write("recipe", name, f.read())

# NumPy archives (the shape model's format): stored entries, as
# numpy.savez writes them, made with the standard library's zipfile.
import io
import zipfile


def npy(descr, shape, payload):
    dims = "()" if not shape else "(" + ", ".join(str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"
    h = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, dims)
    h += " " * ((64 - (10 + len(h) + 1) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h.encode() + payload


def npz(arrays):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, data in arrays:
            z.writestr(zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0)), data)
    return buf.getvalue()


write("npz", "model.npz", npz([
    ("mean", npy("<f4", [2, 3], struct.pack("<6f", 1.5, -2, 3.25, 0, 7, 8))),
    ("components", npy("<f4", [1, 2, 3], struct.pack("<6f", 1, 0, 0, 0, 0, 0))),
    ("variances", npy("<f8", [1], struct.pack("<d", 4.0))),
    ("vertices", npy("<u4", [2], struct.pack("<2I", 0, 1))),
    ("triangles", npy("<u4", [0, 3], b"")),
]))
write("npz", "scalar_i4.npz", npz([("n", npy("<i4", [], struct.pack("<i", -7)))]))
