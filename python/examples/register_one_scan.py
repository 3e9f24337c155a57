"""Register the reference onto one scan, measure it, compare MeshMonk, load the corpus.

    python python/examples/register_one_scan.py [CORPUS]

CORPUS is a built demo corpus (default demo-corpus, from
`cargo run --release -- recipes/demo.toml`): its generated scans in
CORPUS/synth carry dense ground truth, so the correspondence error of a
registration can be measured. MeshMonk (`pip install meshmonk`) is
compared when it is installed. docs/python.md shows the output.
"""

import sys
import time
from pathlib import Path

import numpy as np

import facecorpus as fc

corpus = Path(sys.argv[1] if len(sys.argv) > 1 else "demo-corpus")
synth = corpus / "synth"

# 1. One scan, the reference, their landmarks (files, or dicts of arrays).
scan = fc.read_mesh(synth / "face_000.txt")
ref = fc.read_mesh(synth / "reference.off")
print(f"scan: {len(scan.vertices)} vertices ({scan.report['variant']}); reference: {len(ref.vertices)}")
t = time.perf_counter()
r = fc.register(
    scan.vertices, scan.triangles, ref.vertices, ref.triangles,
    synth / "face_000.landmarks.json", synth / "reference.landmarks.json",
    scan_colours=scan.colours,
)
print(f"registered in {time.perf_counter() - t:.2f} s; distance to the scan {r.report['distance']['mean']:.3f} mm")

# 2. The correspondence error against the dense ground truth (vertex i of
#    the truth is where reference vertex i belongs), over the vertices
#    whose true position the scan covers (within 2 mm of it), as the build
#    measures it.
truth = fc.read_mesh(synth / "face_000.truth.off").vertices
try:
    from scipy.spatial import cKDTree

    covered = cKDTree(scan.vertices).query(truth)[0] <= 2.0
except ImportError:
    covered = np.ones(len(truth), bool)
err = np.linalg.norm(r.vertices - truth, axis=1)[covered]
print(f"facecorpus: correspondence error {err.mean():.2f} mm mean, {np.percentile(err, 95):.2f} mm p95 over {covered.sum()} vertices")

# 3. MeshMonk on the same case, when installed: its pyramid registration,
#    the reference first moved onto the scan by a similarity fit on the
#    shared landmarks (as docs/registration.md's comparison does).
try:
    import meshmonk
except ImportError:
    meshmonk = None
if meshmonk is not None:
    import json

    def landmarks(path):
        return json.loads(Path(path).read_text())["landmarks"]

    a, b = landmarks(synth / "reference.landmarks.json"), landmarks(synth / "face_000.landmarks.json")
    names = sorted(set(a) & set(b))
    P, Q = np.array([a[n] for n in names]), np.array([b[n] for n in names])
    # Umeyama: the rotation, scale and shift taking P onto Q.
    mp, mq = P.mean(0), Q.mean(0)
    U, S, Vt = np.linalg.svd((Q - mq).T @ (P - mp))
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = (S * np.diag(D)).sum() / ((P - mp) ** 2).sum()
    floating = s * (ref.vertices - mp) @ R.T + mq

    def features(v, f):
        n = np.zeros_like(v)
        c = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        for k in range(3):
            np.add.at(n, f[:, k], c)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        return np.hstack([v, n]).astype(np.float32)

    t = time.perf_counter()
    m = meshmonk.pyramid_register(
        floating_features=features(floating, ref.triangles.astype(np.int64)),
        target_features=features(scan.vertices, scan.triangles.astype(np.int64)),
        floating_faces=ref.triangles.astype(np.int32),
        target_faces=scan.triangles.astype(np.int32),
        floating_flags=np.ones(len(floating), np.float32),
        target_flags=np.ones(len(scan.vertices), np.float32),
    )
    secs = time.perf_counter() - t
    mm_err = np.linalg.norm(np.asarray(m.aligned_features)[:, :3] - truth, axis=1)[covered]
    print(f"MeshMonk {meshmonk.__version__ if hasattr(meshmonk, '__version__') else ''}: "
          f"correspondence error {mm_err.mean():.2f} mm mean, {np.percentile(mm_err, 95):.2f} mm p95 ({secs:.1f} s)")

# 4. The whole corpus as one array, and its mean face.
c = fc.load_corpus(corpus)
mean = c.shapes.mean(axis=0)
print(f"corpus: {c.shapes.shape[0]} faces x {c.shapes.shape[1]} vertices; "
      f"{c.faces.num_rows} rows of faces.parquet; mean face spans "
      + " x ".join(f"{x:.0f}" for x in np.ptp(mean, axis=0)) + " mm (x, y, z)")
fc.write_mesh("mean-face.off", mean, c.triangles)
train = fc.load_corpus(corpus, split="train")
print(f"train split: {len(train.ids)} faces")
