"""The Python package against the command line and the corpus's own files.

Run by `.ci/run` (scripts/python-tests.sh) on a wheel built by `maturin
build --release` and installed into a fresh virtual environment. Needs the
command line (`FACECORPUS_BIN`, default `target/release/build-corpus`) and
the real scans (`FACECORPUS_SAMPLES`, default `../shared/data`); a missing
one fails the tests with what to do, it does not skip them.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import threading
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import trimesh

import facecorpus as fc

ROOT = Path(__file__).resolve().parents[2]


def _bin() -> Path:
    p = Path(os.environ.get("FACECORPUS_BIN", ROOT / "target" / "release" / "build-corpus"))
    if not p.is_file():
        pytest.fail(
            f"the command line is not at {p}: run `cargo build --release --locked` first, "
            "or set FACECORPUS_BIN"
        )
    return p


def _samples() -> Path:
    p = Path(os.environ.get("FACECORPUS_SAMPLES", ROOT.parent / "shared" / "data"))
    if not (p / "meshmonk" / "Template.obj").is_file():
        pytest.fail(
            f"the real scans are not at {p} (no meshmonk/Template.obj): set FACECORPUS_SAMPLES "
            "to the shared data folder"
        )
    return p


def cli(*args: object, ok: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([str(_bin()), *map(str, args)], capture_output=True, text=True)
    if ok:
        assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="session")
def scans(tmp_path_factory) -> Path:
    """Five synthetic scans of 6,000 vertices with landmarks, and a reference."""
    d = tmp_path_factory.mktemp("scans")
    cli("synth", "--out", d, "--faces", 5, "--vertices", 6000, "--reference-vertices", 2500, "--seed", 9)
    return d


def _landmark_dict(path: Path) -> dict:
    doc = json.loads(path.read_text())
    return {k: np.array(v) for k, v in doc["landmarks"].items()}


def test_the_version_is_the_crate_s():
    text = (ROOT / "Cargo.toml").read_text()
    m = re.search(r'\[workspace\.package\]\s*version\s*=\s*"([^"]+)"', text)
    assert m, "no [workspace.package] version in Cargo.toml"
    assert fc.__version__ == m.group(1)
    from importlib.metadata import version

    assert version("facecorpus") == m.group(1)
    assert len(fc.LANDMARKS) == 16 and fc.LANDMARKS[1] == "nasion"


@pytest.mark.parametrize("ext", ["off", "obj", "ply"])
def test_meshes_written_here_read_the_same_in_trimesh_and_back(scans, tmp_path, ext):
    scan = fc.read_mesh(scans / "face_000.txt")
    assert scan.report["variant"] == "BJUT text"
    assert scan.colours is not None and scan.colours.shape == scan.vertices.shape
    out = tmp_path / f"face.{ext}"
    fc.write_mesh(out, scan.vertices, scan.triangles, scan.colours)
    back = fc.read_mesh(out)
    t = trimesh.load(out, process=False, maintain_order=True)
    # Both readers parse the same text or bytes: the same numbers, in order.
    assert np.array_equal(back.vertices, np.asarray(t.vertices))
    assert np.array_equal(back.triangles, np.asarray(t.faces))
    assert len(back.vertices) == len(scan.vertices)
    assert np.allclose(back.vertices, scan.vertices, atol=1e-4)
    assert np.array_equal(back.triangles, scan.triangles)
    if ext != "obj":
        assert back.colours is not None
        assert np.abs(back.colours - scan.colours).max() <= 1 / 255


@pytest.mark.parametrize("ext", ["off", "obj", "ply", "stl"])
def test_meshes_trimesh_writes_read_here_as_trimesh_reads_them(tmp_path, ext):
    box = trimesh.creation.icosphere(subdivisions=2, radius=50.0)
    out = tmp_path / f"sphere.{ext}"
    box.export(out)
    ours = fc.read_mesh(out)
    theirs = trimesh.load(out, process=False)
    if ext == "stl":
        # STL keeps no shared vertices: ours merges identical corners
        # (trimesh, unprocessed, keeps three per facet); the same points,
        # the same surface.
        assert len(ours.vertices) == len(box.vertices)
        assert np.array_equal(np.unique(ours.vertices, axis=0), np.unique(theirs.vertices, axis=0))
        assert np.isclose(
            trimesh.Trimesh(ours.vertices, ours.triangles, process=False).area, theirs.area
        )
        assert ours.report["variant"] == "STL binary"
    else:
        assert np.array_equal(ours.vertices, np.asarray(theirs.vertices))
        assert np.array_equal(ours.triangles, np.asarray(theirs.faces))


def test_register_gives_the_command_line_s_vertices_bit_for_bit(scans, tmp_path):
    scan_path = scans / "face_000.txt"
    ref_path = scans / "reference.off"
    lm_path = scans / "face_000.landmarks.json"
    out = tmp_path / "cli.off"
    report = tmp_path / "cli.json"
    cli("register", scan_path, "--reference", ref_path, "--landmarks", lm_path, "--out", out, "--report", report)
    scan = fc.read_mesh(scan_path)
    ref = fc.read_mesh(ref_path)
    ref_lm = ref_path.with_suffix(".landmarks.json")
    for scan_lm in (lm_path, _landmark_dict(lm_path)):
        r = fc.register(
            scan.vertices, scan.triangles, ref.vertices, ref.triangles, scan_lm, ref_lm,
            scan_colours=scan.colours,
        )
        assert r.vertices.shape == ref.vertices.shape
        assert np.array_equal(r.vertices, fc.read_mesh(out).vertices)
        mine = tmp_path / "py.off"
        fc.write_mesh(mine, r.vertices, ref.triangles)
        assert mine.read_bytes() == out.read_bytes()
    theirs = json.loads(report.read_text())
    for k in ("steps", "distance", "rays", "gates", "gates_failed", "landmarks_used"):
        assert r.report[k] == theirs[k], k
    assert set(r.report["ms"]) == set(theirs["ms"])


def test_register_on_a_real_scan_matches_the_command_line(tmp_path):
    d = _samples() / "meshmonk"
    template, scan_path = d / "Template.obj", d / "DemoFace_10K.obj"
    out = tmp_path / "cli.off"
    cli(
        "register", scan_path, "--landmarks", d / "DemoFace.landmarks.json", "--reference", template,
        "--up", "+y", "--front", "+z", "--out", out,
    )
    scan, ref = fc.read_mesh(scan_path), fc.read_mesh(template)
    r = fc.register(
        scan.vertices, scan.triangles, ref.vertices, ref.triangles,
        d / "DemoFace.landmarks.json", d / "Template.landmarks.json",
        scan_colours=scan.colours, up="+y", front="+z",
    )
    assert np.array_equal(r.vertices, fc.read_mesh(out).vertices)


def test_register_with_detected_landmarks_matches_the_command_line(scans, tmp_path):
    scan_path, ref_path = scans / "face_003.txt", scans / "reference.off"
    out = tmp_path / "cli.off"
    cli("register", scan_path, "--reference", ref_path, "--out", out)
    scan, ref = fc.read_mesh(scan_path), fc.read_mesh(ref_path)
    r = fc.register(
        scan.vertices, scan.triangles, ref.vertices, ref.triangles, None,
        scans / "reference.landmarks.json", scan_colours=scan.colours,
    )
    assert r.report["detected"] is not None
    assert np.array_equal(r.vertices, fc.read_mesh(out).vertices)


def test_detect_gives_the_command_line_s_landmarks(scans, tmp_path):
    scan_path = scans / "face_001.txt"
    out = tmp_path / "lm.json"
    report = tmp_path / "report.json"
    cli("detect", scan_path, "--out", out, "--report", report)
    scan = fc.read_mesh(scan_path)
    d = fc.detect(scan.vertices, scan.triangles, scan.colours)
    theirs = json.loads(out.read_text())["landmarks"]
    assert sorted(d.landmarks) == sorted(theirs)
    for k, p in d.landmarks.items():
        assert p.shape == (3,) and p.tolist() == theirs[k], k
    assert d.report["mouth"] == json.loads(report.read_text())["mouth"]


def test_a_sphere_is_refused_with_the_command_line_s_message(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=5, radius=90.0)
    path = tmp_path / "ball.off"
    fc.write_mesh(path, ball.vertices, ball.faces)
    r = cli("detect", path, "--out", tmp_path / "lm.json", ok=False)
    assert r.returncode != 0
    with pytest.raises(fc.FacecorpusError) as e:
        fc.detect(ball.vertices, ball.faces, name=str(path))
    assert f"error: {e.value}" in r.stderr


# The readers' own cases (tests/it/readers.rs): the same message, this file's path.
OBJ_REFUSED = [
    (
        b"v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n",
        "line 2: expected y as a finite number, found `nan` (not finite) (NaN and infinite "
        "values are not allowed; fix or remove the vertex)",
    ),
    (
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
        "line 4: expected a vertex index from 1 to 3, found vertex index `4` (the face refers "
        "to an element that does not exist)",
    ),
    (
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2",
        "line 4: expected a face with at least 3 vertices, found 2 vertices: `f 1 2` (the file "
        "ends in the middle of this line: it is truncated)",
    ),
]


@pytest.mark.parametrize("data,message", OBJ_REFUSED)
def test_a_broken_obj_is_refused_as_the_readers_tests_say(tmp_path, data, message):
    path = tmp_path / "t.obj"
    path.write_bytes(data)
    with pytest.raises(fc.FacecorpusError) as e:
        fc.read_mesh(path)
    assert str(e.value) == f"{path}: {message}"


def test_data_dropped_by_the_reader_is_in_the_report(tmp_path):
    path = tmp_path / "t.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/2 3/3\n")
    m = fc.read_mesh(path)
    assert m.triangles.tolist() == [[0, 1, 2]]
    assert len(m.report["warnings"]) == 1 and "texture" in m.report["warnings"][0], m.report


def test_bad_input_raises_with_the_place_and_what_was_expected(tmp_path):
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    r = cli("info", bad, ok=False)
    with pytest.raises(fc.FacecorpusError) as e:
        fc.read_mesh(bad)
    assert str(bad) in str(e.value) and "line 6" in str(e.value), e.value
    assert str(e.value) in r.stderr
    with pytest.raises(FileNotFoundError):
        fc.read_mesh(tmp_path / "missing.ply")
    v = np.zeros((3, 3))
    with pytest.raises(fc.FacecorpusError, match="triangle 0"):
        fc.write_mesh(tmp_path / "x.off", v, [[0, 1, 3]])
    with pytest.raises(fc.FacecorpusError, match="index -1"):
        fc.write_mesh(tmp_path / "x.off", v, [[0, 1, -1]])
    with pytest.raises(ValueError, match=r"shape \(V, 3\)"):
        fc.write_mesh(tmp_path / "x.off", np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(TypeError, match="integer"):
        fc.write_mesh(tmp_path / "x.off", v, [[0.0, 1.0, 2.0]])
    with pytest.raises(fc.FacecorpusError, match="non-finite"):
        fc.write_mesh(tmp_path / "x.off", np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]])
    assert not (tmp_path / "x.off").exists()
    with pytest.raises(fc.FacecorpusError, match="unknown landmark `nose`"):
        fc.register(v, [[0, 1, 2]], v, [[0, 1, 2]], {"nose": [0, 0, 0]}, {"pronasal": [0, 0, 0]})
    with pytest.raises(ValueError, match="reference_landmarks"):
        fc.register(v, [[0, 1, 2]], v, [[0, 1, 2]])
    with pytest.raises(fc.FacecorpusError, match="units must be mm, cm or m, not inch"):
        fc.detect(v, [[0, 1, 2]], units="inch")
    with pytest.raises(fc.FacecorpusError, match="--up"):
        fc.detect(v, [[0, 1, 2]], up="sideways")
    with pytest.raises(fc.FacecorpusError, match="0 worker threads: give 1 to 1024"):
        fc.detect(v, [[0, 1, 2]], threads=0)


def test_the_gil_is_released_while_a_registration_runs(scans):
    scan = fc.read_mesh(scans / "face_002.txt")
    ref = fc.read_mesh(scans / "reference.off")
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    while count[0] == 0:
        pass
    before = count[0]
    fc.register(
        scan.vertices, scan.triangles, ref.vertices, ref.triangles,
        scans / "face_002.landmarks.json", scans / "reference.landmarks.json",
    )
    during = count[0] - before
    stop.set()
    t.join()
    # Holding the GIL, the registration would leave the other thread a
    # switch interval or two at most: a few thousand increments, not the
    # millions it counts in the registration's hundreds of milliseconds.
    assert during > 100_000, during


def test_build_then_load_corpus_and_model_match_the_tables(scans, tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text(
        f'[corpus]\nname = "py"\noutput = "out"\n[input]\nfolder = "{scans}"\nglob = "face_*.txt"\n'
        f'[reference]\nmesh = "{scans / "reference.off"}"\n[landmarks]\nsource = "file"\n'
        "[split]\ntest_fraction = 0.0\n"
    )
    calls = []
    summary = fc.build(recipe, threads=2, progress=lambda *a: calls.append(a))
    assert summary["faces_ok"] == 5 and summary["rejected"] == []
    assert sorted(c[1] for c in calls) == [1, 2, 3, 4, 5]
    assert {(c[0], c[2]) for c in calls} == {("faces", 5)}
    root = tmp_path / "out"
    corpus = fc.load_corpus(root)
    assert corpus.ids == [f"face_00{i}" for i in range(5)]
    table = pq.read_table(root / "shapes.parquet")
    n, v = len(corpus.ids), len(corpus.reference)
    assert corpus.shapes.shape == (n, v, 3) and corpus.shapes.dtype == np.float32
    xyz = np.stack([table.column(c).to_numpy() for c in "xyz"], axis=-1)
    assert np.array_equal(corpus.shapes.reshape(-1, 3), xyz)
    assert table.column("face").to_pylist() == [f for f in corpus.ids for _ in range(v)]
    for i, face in enumerate(corpus.ids):
        mesh = fc.read_mesh(root / "meshes" / f"{face}.off")
        assert np.array_equal(mesh.vertices.astype(np.float32), corpus.shapes[i])
        assert np.array_equal(mesh.triangles, corpus.triangles)
    assert corpus.faces.column("face").to_pylist() == corpus.ids
    assert corpus.landmarks is not None and set(corpus.landmarks.column("face").to_pylist()) == set(corpus.ids)
    assert len(fc.load_corpus(root, split="test").ids) == 0
    assert fc.load_corpus(root, split="train").ids == corpus.ids
    # Again, with tqdm's bar: every face reused, the same corpus.
    before = (root / "manifest.json").read_bytes()
    again = fc.build(recipe, progress=True)
    assert again["reused"] == 5 and again["computed"] == 0
    assert (root / "manifest.json").read_bytes() == before
    # The shape model, as numpy reads it and as registration does.
    model = fc.load_model(root)
    with np.load(root / "model" / "shape-model.npz") as m:
        assert np.array_equal(model.mean, m["mean"])
        assert np.array_equal(model.components, m["components"])
    k = len(model.variances)
    basis = model.components.reshape(k, -1).astype(np.float64)
    assert np.allclose(basis @ basis.T, np.eye(k), atol=1e-5)
    assert np.allclose(model.instance(np.zeros(k)), model.mean)
    assert model.sample(3, seed=1).shape == (3,) + model.mean.shape
    assert model.info["components"] == k and model.info["vertices"] == len(model.mean)
    assert model.quality is not None and model.quality.column("components").to_pylist()[-1] == k
    # Model-guided registration: the command line's, bit for bit.
    scan = fc.read_mesh(scans / "face_000.txt")
    ref = fc.read_mesh(scans / "reference.off")
    out = tmp_path / "prior.off"
    cli(
        "register", scans / "face_000.txt", "--reference", scans / "reference.off",
        "--landmarks", scans / "face_000.landmarks.json", "--model-prior", root, "--out", out,
    )
    r = fc.register(
        scan.vertices, scan.triangles, ref.vertices, ref.triangles,
        scans / "face_000.landmarks.json", scans / "reference.landmarks.json",
        scan_colours=scan.colours, model_prior=root,
    )
    assert np.array_equal(r.vertices, fc.read_mesh(out).vertices)


def test_load_corpus_refuses_a_damaged_shapes_table(scans, tmp_path):
    import pyarrow as pa

    recipe = tmp_path / "recipe.toml"
    recipe.write_text(
        f'[corpus]\nname = "py"\noutput = "out"\n[input]\nfolder = "{scans}"\nglob = "face_00[01].txt"\n'
        f'[reference]\nmesh = "{scans / "reference.off"}"\n[landmarks]\nsource = "file"\n[model]\nenabled = false\n'
    )
    fc.build(recipe, progress=False)

    def boom(phase, done, total):
        raise RuntimeError(f"boom at {done} of {total}")

    # A callback's exception reaches the caller once the build is done.
    with pytest.raises(RuntimeError, match="boom at 1 of 2"):
        fc.build(recipe, progress=boom, threads=1)
    root = tmp_path / "out"
    t = pq.read_table(root / "shapes.parquet")
    pq.write_table(t.slice(1), root / "shapes.parquet")
    with pytest.raises(fc.FacecorpusError, match="rebuild the corpus"):
        fc.load_corpus(root)
    swapped = pa.concat_tables([t.slice(1, 1), t.slice(0, 1), t.slice(2)])
    pq.write_table(swapped, root / "shapes.parquet")
    with pytest.raises(fc.FacecorpusError, match="row 0: expected vertex 0, found 1"):
        fc.load_corpus(root)
    with pytest.raises(FileNotFoundError, match="shapes.parquet: no such file"):
        fc.load_corpus(tmp_path)
