#!/usr/bin/env python3
"""MeshMonk as a release baseline (src/release/baselines.rs runs it).

Usage:
    python3 meshmonk_baseline.py IN OUT

IN holds, per face, `<face>.floating.off` (the reference after a similarity
fit on the face's landmarks) and `<face>.scan.off` (the scan as the build
prepared it, canonical frame, mm). For each face this runs MeshMonk's
pyramid registration with its default parameters (floating = the aligned
reference, target = the scan) and writes the registered reference to
`OUT/<face>.off` (the reference's vertex order and triangles). Prints the
MeshMonk version on its first line. Needs `pip install meshmonk numpy`.
"""
import sys
from pathlib import Path

import meshmonk
import numpy as np


def read_off(path):
    words = []
    for line in Path(path).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            words.extend(line.split())
    if words[0] != "OFF":
        raise SystemExit(f"{path}: not an OFF file")
    nv, nf = int(words[1]), int(words[2])
    at = 4
    v = np.array(words[at : at + 3 * nv], dtype=float).reshape(nv, 3)
    at += 3 * nv
    f = np.array(words[at : at + 4 * nf], dtype=np.int64).reshape(nf, 4)[:, 1:]
    return v, f.astype(np.int32)


def normals(v, f):
    n = np.zeros_like(v)
    c = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for k in range(3):
        np.add.at(n, f[:, k], c)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def write_off(path, v, f):
    lines = ["OFF", f"{len(v)} {len(f)} 0"]
    lines += [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
    lines += [f"3 {a} {b} {c}" for a, b, c in f]
    Path(path).write_text("\n".join(lines) + "\n")


def main(src, dst):
    src, dst = Path(src), Path(dst)
    dst.mkdir(parents=True, exist_ok=True)
    print(f"meshmonk {getattr(meshmonk, '__version__', 'unknown')}", flush=True)
    feats = lambda v, f: np.hstack([v, normals(v, f)]).astype(np.float32)
    for floating in sorted(src.glob("*.floating.off")):
        name = floating.name[: -len(".floating.off")]
        fv, ff = read_off(floating)
        sv, sf = read_off(src / f"{name}.scan.off")
        r = meshmonk.pyramid_register(
            floating_features=feats(fv, ff),
            target_features=feats(sv, sf),
            floating_faces=ff,
            target_faces=sf,
            floating_flags=np.ones(len(fv), np.float32),
            target_flags=np.ones(len(sv), np.float32),
        )
        out = np.asarray(r.aligned_features, dtype=float)[:, :3]
        write_off(dst / f"{name}.off", out, ff)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
