"""facecorpus: dense-correspondence 3D face corpora, from Python.

The same Rust code as the ``build-corpus`` command, on numpy arrays:

* :func:`read_mesh` / :func:`write_mesh`: every format the tool reads
  (BJUT text, OFF and its variants, OBJ, PLY, STL), vertex order kept;
* :func:`register`: the reference face registered onto one scan (spline,
  refit, normal-ray ICP), as ``build-corpus register``;
* :func:`detect`: the 16 landmarks of one scan, as ``build-corpus detect``;
* :func:`build`: a whole corpus from a recipe, with a progress bar;
* :func:`load_corpus` / :func:`load_model`: a built corpus, or its shape
  model, as arrays.

Lengths are in the meshes' own units and frame on the way in and out of
``register`` and ``detect`` (``units``, ``up`` and ``front`` say what they
are); a corpus is in the canonical frame (+z up, +y toward the viewer, +x
to the subject's right) in millimetres. Errors are :class:`FacecorpusError`
(a ``ValueError``) with the command line's message, or ``FileNotFoundError``
and ``OSError`` for files.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Union

import numpy as np

from . import _native
from ._native import FacecorpusError

__all__ = [
    "FacecorpusError",
    "Mesh",
    "Registration",
    "Detection",
    "Corpus",
    "ShapeModel",
    "LANDMARKS",
    "read_mesh",
    "write_mesh",
    "register",
    "detect",
    "build",
    "load_corpus",
    "load_model",
    "__version__",
]

__version__: str = _native.version()

#: The 16 landmark names (schemas/landmarks.md), in their file order.
LANDMARKS: List[str] = list(_native.landmark_names())

PathLike = Union[str, "os.PathLike[str]"]
Landmarks = Union[Dict[str, Any], PathLike]


class Mesh(NamedTuple):
    """A mesh as read: positions, triangles, colours and what was read."""

    #: ``(V, 3)`` float64 positions, in file order, exactly as written.
    vertices: np.ndarray
    #: ``(T, 3)`` uint32 vertex indices (polygons fan-triangulated).
    triangles: np.ndarray
    #: ``(V, 3)`` float32 RGB in [0, 1], or None when the file has none.
    colours: Optional[np.ndarray]
    #: What the reader read, kept and dropped (``build-corpus info --json``).
    report: Dict[str, Any]


class Registration(NamedTuple):
    """A registered face: the reference's vertices on the scan."""

    #: ``(V_reference, 3)`` float64, in the scan's frame and units, rounded
    #: to float32 as the command line writes them; the reference's
    #: triangles go with them.
    vertices: np.ndarray
    #: The ``--report`` of ``build-corpus register``: distances per step,
    #: ray outcomes, time per stage, gate metrics, landmarks used.
    report: Dict[str, Any]


class Detection(NamedTuple):
    """Detected landmarks and what detection found."""

    #: Landmark name to a ``(3,)`` float64 position, in the scan's frame
    #: and units.
    landmarks: Dict[str, np.ndarray]
    #: The ``--report`` of ``build-corpus detect`` (canonical frame, mm).
    report: Dict[str, Any]


def _vertices(a: Any, name: str) -> np.ndarray:
    v = np.ascontiguousarray(a, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{name}: expected an array of shape (V, 3), found {v.shape}")
    return v


def _triangles(a: Any, name: str) -> np.ndarray:
    t = np.asarray(a)
    if t.size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if not np.issubdtype(t.dtype, np.integer):
        raise TypeError(f"{name}: expected integer vertex indices, found dtype {t.dtype}")
    if t.ndim != 2 or t.shape[1] != 3:
        raise ValueError(f"{name}: expected an array of shape (T, 3), found {t.shape}")
    if t.dtype == np.uint64 and t.size and t.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{name}: vertex index {t.max()} is too large")
    return np.ascontiguousarray(t, dtype=np.int64)


def _colours(a: Any, name: str) -> Optional[np.ndarray]:
    if a is None:
        return None
    c = np.ascontiguousarray(a, dtype=np.float32)
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"{name}: expected an array of shape (V, 3), found {c.shape}")
    return c


def _landmarks(lm: Optional[Landmarks], name: str) -> Any:
    """A landmark file's path as a string, or a dict of name to (x, y, z)."""
    if lm is None:
        return None
    if isinstance(lm, (str, os.PathLike)):
        return os.fspath(lm)
    if not isinstance(lm, dict):
        raise TypeError(
            f"{name}: expected a dict of landmark name to (x, y, z), or a landmark file's path"
        )
    out = {}
    for k, p in lm.items():
        a = np.asarray(p, dtype=np.float64)
        if a.shape != (3,):
            raise ValueError(f"{name}: expected 3 coordinates for {k!r}, found shape {a.shape}")
        out[k] = (float(a[0]), float(a[1]), float(a[2]))
    return out


def _path(p: Optional[PathLike]) -> Optional[str]:
    return None if p is None else os.fspath(p)


def read_mesh(path: PathLike) -> Mesh:
    """Reads a scan or mesh in any format the tool reads.

    The format comes from the extension (``.txt``/``.bjut``, ``.off`` and
    its variants, ``.obj``, ``.ply``, ``.stl``). Data the file holds but
    facecorpus does not keep, or drops because it is broken, is listed in
    ``report`` (``warnings``, ``ignored``).
    """
    v, t, c, report = _native.read_mesh(os.fspath(path))
    return Mesh(v, t, c, json.loads(report))


def write_mesh(
    path: PathLike,
    vertices: Any,
    triangles: Any,
    colours: Any = None,
) -> None:
    """Writes a mesh as ``.off``, ``.obj``, ``.ply`` or BJUT ``.txt`` (by its
    extension), in the given vertex order, atomically (a temporary file
    renamed into place)."""
    _native.write_mesh(
        os.fspath(path),
        _vertices(vertices, "vertices"),
        _triangles(triangles, "triangles"),
        _colours(colours, "colours"),
    )


def register(
    scan_vertices: Any,
    scan_triangles: Any,
    reference_vertices: Any,
    reference_triangles: Any,
    scan_landmarks: Optional[Landmarks] = None,
    reference_landmarks: Optional[Landmarks] = None,
    *,
    scan_colours: Any = None,
    preset: str = "default",
    model: Optional[PathLike] = None,
    model_prior: Optional[PathLike] = None,
    up: str = "+z",
    front: Optional[str] = None,
    units: str = "mm",
    smooth_iterations: int = 10,
    despike_iterations: int = 5,
    face_check: bool = True,
    face_parts: bool = True,
    gates: bool = True,
    threads: Optional[int] = None,
    scan_name: str = "scan",
    reference_name: str = "reference",
) -> Registration:
    """Registers the reference face onto one scan, as ``build-corpus register``.

    Landmarks are a dict of landmark name (:data:`LANDMARKS`) to ``(x, y,
    z)`` in the meshes' units, or the path of a landmark file
    (schemas/landmarks.md, its own units). Without ``scan_landmarks`` they
    are detected (with ``model``, the trained detector's eye corners and
    nostrils too). ``reference_landmarks`` are required: the spline needs
    them. ``model_prior`` names a shape model of faces registered on this
    reference (a corpus folder, its ``model/`` or its ``.npz``) that guides
    the fit. The other keywords are the command line's options of the same
    name (``face_check=False`` is ``--no-face-check``, ``gates=False`` is
    ``--no-gates``). The GIL is released while it runs.

    The result is the command line's, bit for bit, for the same inputs:
    the same vertices that ``--out`` writes and the same report (but the
    times, and ``read``, which is empty for arrays).
    """
    if reference_landmarks is None:
        raise ValueError(
            "reference_landmarks: the reference's landmarks are needed (a dict of name to "
            "(x, y, z), or the path of its landmark file, such as reference.landmarks.json)"
        )
    v, report = _native.register(
        _vertices(scan_vertices, "scan_vertices"),
        _triangles(scan_triangles, "scan_triangles"),
        _vertices(reference_vertices, "reference_vertices"),
        _triangles(reference_triangles, "reference_triangles"),
        _landmarks(scan_landmarks, "scan_landmarks"),
        _landmarks(reference_landmarks, "reference_landmarks"),
        _colours(scan_colours, "scan_colours"),
        preset,
        _path(model),
        _path(model_prior),
        up,
        front,
        units,
        int(smooth_iterations),
        int(despike_iterations),
        bool(face_check),
        bool(face_parts),
        bool(gates),
        threads,
        scan_name,
        reference_name,
    )
    return Registration(v, json.loads(report))


def detect(
    vertices: Any,
    triangles: Any,
    colours: Any = None,
    model: Optional[PathLike] = None,
    up: str = "+z",
    front: Optional[str] = None,
    units: str = "mm",
    *,
    face_check: bool = True,
    face_parts: bool = True,
    threads: Optional[int] = None,
    name: str = "scan",
) -> Detection:
    """Detects the landmarks of one scan, as ``build-corpus detect``.

    Without ``model`` the expert rules find 10 landmarks; a trained model
    (``landmark-model.json``) adds the eye corners and nostrils. Colours
    (``(V, 3)`` in [0, 1]) let the mouth corners be found by lip colour.
    ``up`` and ``front`` are the scan's axes (``up="auto"`` finds them);
    ``front=None`` is +y, or found with ``up="auto"``. A mesh that is not a
    face, or is upside down in the frame given, raises
    :class:`FacecorpusError` saying why (``face_check=False`` skips the
    check). The GIL is released while it runs.
    """
    lm, report = _native.detect(
        _vertices(vertices, "vertices"),
        _triangles(triangles, "triangles"),
        _colours(colours, "colours"),
        _path(model),
        up,
        front,
        units,
        bool(face_check),
        bool(face_parts),
        threads,
        name,
    )
    return Detection(dict(lm), json.loads(report))


def _progress_callback(progress: Any) -> Optional[Callable[[str, int, int], None]]:
    if progress is None or progress is False:
        return None
    if callable(progress):
        return progress
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    bars: Dict[str, Any] = {}

    def tick(phase: str, done: int, total: int) -> None:
        bar = bars.get(phase)
        if bar is None:
            label = "training faces" if phase == "train" else "faces"
            bar = bars[phase] = tqdm(total=total, desc=label, unit="face")
        # Calls from two workers may arrive out of order: the bar only
        # moves forward, and closes once, at the total.
        if done > bar.n:
            bar.update(done - bar.n)
            if bar.n >= total:
                bar.close()

    return tick


def build(
    recipe: PathLike,
    threads: Optional[int] = None,
    progress: Union[bool, Callable[[str, int, int], None], None] = True,
    cache: Optional[PathLike] = None,
    strict: bool = False,
) -> Dict[str, Any]:
    """Builds (or updates) the corpus a recipe describes, as ``build-corpus RECIPE``.

    ``progress=True`` shows a tqdm bar when tqdm is installed; a callable
    is called as ``progress(phase, done, total)`` after every face
    (``phase`` is ``"train"`` while a landmark model's training faces are
    prepared, then ``"faces"``); ``False`` shows nothing. ``cache`` is
    ``--cache``; with ``strict`` a rejected scan raises
    :class:`FacecorpusError` (after the corpus is written, as ``--strict``).
    Returns the build's summary: faces computed, reused and rejected (with
    the reasons), time per stage, warnings.
    """
    summary = _native.build(
        os.fspath(recipe), threads, _progress_callback(progress), _path(cache), bool(strict)
    )
    return json.loads(summary)


@dataclass
class Corpus:
    """A built corpus as arrays (schemas/tables.md).

    ``shapes[i]`` is face ``ids[i]`` registered on the reference: vertex
    ``j`` is the same anatomical point on every face.
    """

    #: The corpus folder.
    path: Path
    #: Face ids of the registered faces, in the corpus's order (by id).
    ids: List[str]
    #: ``(n_faces, n_vertices, 3)`` float32, mm, canonical frame.
    shapes: np.ndarray
    #: ``faces.parquet``'s rows of those faces, in the same order (pyarrow).
    faces: Any
    #: ``faces.parquet`` whole: every scan, rejected ones with their reason.
    all_faces: Any
    #: ``landmarks.parquet`` for those faces (file, detected, registered).
    landmarks: Any
    #: ``(T, 3)`` uint32: the reference's triangles, shared by every face.
    triangles: np.ndarray
    #: ``(n_vertices, 3)`` float64: the reference as the corpus holds it.
    reference: np.ndarray
    #: ``manifest.json``: the corpus's name, version and file hashes.
    manifest: Dict[str, Any] = field(default_factory=dict)

    def mesh(self, i: int) -> Mesh:
        """Face ``i`` as a mesh (with the reference's triangles)."""
        return Mesh(self.shapes[i].astype(np.float64), self.triangles, None, {})


def load_corpus(path: PathLike, split: Optional[str] = None) -> Corpus:
    """Loads a built corpus: its registered shapes as one array, and its tables.

    ``split`` keeps the ``"train"`` or ``"test"`` faces only. The shapes
    come from ``shapes.parquet``; its layout is checked (every face the same
    vertices, in order), so a damaged table raises instead of giving
    misaligned faces.
    """
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    root = Path(os.fspath(path))
    if split not in (None, "train", "test"):
        raise ValueError(f"split must be None, 'train' or 'test', not {split!r}")
    for name in ("shapes.parquet", "faces.parquet", "reference.off"):
        if not (root / name).is_file():
            raise FileNotFoundError(
                f"{root / name}: no such file; give the folder a build wrote (its [corpus] output)"
            )
    all_faces = pq.read_table(root / "faces.parquet")
    shapes = pq.read_table(root / "shapes.parquet", columns=["face", "vertex", "x", "y", "z"])
    reference = read_mesh(root / "reference.off")
    n_vertices = len(reference.vertices)
    where = root / "shapes.parquet"
    enc = pc.dictionary_encode(shapes.column("face")).combine_chunks()
    ids = [str(x) for x in enc.dictionary.to_pylist()]
    codes = enc.indices.to_numpy(zero_copy_only=False)
    if len(shapes) != len(ids) * n_vertices:
        raise FacecorpusError(
            f"{where}: expected {n_vertices} rows (the reference's vertices) for each of its "
            f"{len(ids)} faces, found {len(shapes)} rows; rebuild the corpus"
        )
    vertex = shapes.column("vertex").to_numpy()
    for got, want, what in (
        (codes, np.repeat(np.arange(len(ids)), n_vertices), "face"),
        (vertex, np.tile(np.arange(n_vertices), len(ids)), "vertex"),
    ):
        if not np.array_equal(got, want):
            row = int(np.flatnonzero(got != want)[0])
            found = ids[got[row]] if what == "face" else got[row]
            expected = ids[want[row]] if what == "face" else want[row]
            raise FacecorpusError(
                f"{where}: row {row}: expected {what} {expected}, found {found} (each face's "
                "rows together, its vertices in order); rebuild the corpus"
            )
    xyz = np.stack(
        [shapes.column(c).to_numpy().astype(np.float32, copy=False) for c in ("x", "y", "z")],
        axis=-1,
    ).reshape(len(ids), n_vertices, 3)
    rows = {f: i for i, f in enumerate(all_faces.column("face").to_pylist())}
    missing = [f for f in ids if f not in rows]
    if missing:
        raise FacecorpusError(
            f"{root / 'faces.parquet'}: no row for face {missing[0]} of shapes.parquet; rebuild the corpus"
        )
    keep = list(range(len(ids)))
    if split is not None:
        splits = all_faces.column("split").to_pylist()
        keep = [i for i, f in enumerate(ids) if splits[rows[f]] == split]
    ids = [ids[i] for i in keep]
    import pyarrow as pa

    faces = all_faces.take(pa.array([rows[f] for f in ids], type=pa.int64()))
    lm_path = root / "landmarks.parquet"
    landmarks = None
    if lm_path.is_file():
        lm = pq.read_table(lm_path)
        landmarks = lm.filter(pc.is_in(lm.column("face"), value_set=_pa_array(ids)))
    manifest: Dict[str, Any] = {}
    if (root / "manifest.json").is_file():
        manifest = json.loads((root / "manifest.json").read_text())
    return Corpus(
        path=root,
        ids=ids,
        shapes=np.ascontiguousarray(xyz[keep]) if split is not None else xyz,
        faces=faces,
        all_faces=all_faces,
        landmarks=landmarks,
        triangles=reference.triangles,
        reference=reference.vertices,
        manifest=manifest,
    )


def _pa_array(values: List[str]) -> Any:
    """A pyarrow string array (for filters)."""
    import pyarrow as pa

    return pa.array(values, type=pa.string())


@dataclass
class ShapeModel:
    """A corpus's PCA shape model (schemas/tables.md, ``model/``).

    A face is ``mean + sum_i b_i components[i]``, with independent
    coefficients ``b_i`` of variance ``variances[i]`` (mm²).
    """

    #: The ``.npz`` it was read from.
    path: Path
    #: ``(V, 3)`` float32: the mean face at the modelled vertices, mm.
    mean: np.ndarray
    #: ``(K, V, 3)`` float32: orthonormal components, by decreasing variance.
    components: np.ndarray
    #: ``(K,)`` float64: each component's variance, mm².
    variances: np.ndarray
    #: ``(V,)`` uint32: the reference vertex of each model vertex.
    vertices: np.ndarray
    #: ``(T, 3)`` uint32: triangles over model vertices.
    triangles: np.ndarray
    #: ``model.json``: settings, components for 90/95/99 %, quality summary.
    info: Dict[str, Any]
    #: ``quality.parquet``: compactness, generalisation, specificity (pyarrow).
    quality: Any

    def instance(self, coefficients: Any) -> np.ndarray:
        """The face ``mean + sum_i b_i components[i]`` for the first
        ``len(coefficients)`` components, ``(V, 3)`` float64."""
        b = np.asarray(coefficients, dtype=np.float64)
        k = len(b)
        if b.ndim != 1 or k > len(self.variances):
            raise ValueError(f"expected at most {len(self.variances)} coefficients, found shape {b.shape}")
        return self.mean.astype(np.float64) + np.tensordot(b, self.components[:k].astype(np.float64), axes=1)

    def sample(self, n: int = 1, seed: Optional[int] = None) -> np.ndarray:
        """``n`` random faces from the model's Gaussian, ``(n, V, 3)`` float64."""
        rng = np.random.default_rng(seed)
        b = rng.standard_normal((n, len(self.variances))) * np.sqrt(self.variances)
        return np.stack([self.instance(x) for x in b])


def load_model(path: PathLike) -> ShapeModel:
    """Loads a shape model: a corpus folder, its ``model/`` or the ``.npz``.

    The model is checked as ``register --model-prior`` reads it first, so a
    damaged file raises :class:`FacecorpusError` with what is wrong.
    """
    import pyarrow.parquet as pq

    npz = Path(_native.model_file(os.fspath(path)))
    with np.load(npz) as m:
        arrays = {k: m[k] for k in ("mean", "components", "variances", "vertices", "triangles")}
    folder = npz.parent
    info = json.loads((folder / "model.json").read_text()) if (folder / "model.json").is_file() else {}
    quality = pq.read_table(folder / "quality.parquet") if (folder / "quality.parquet").is_file() else None
    return ShapeModel(path=npz, info=info, quality=quality, **arrays)
