"""Type stub of ``facecorpus._native``, the Rust half of the package.

Use the functions of :mod:`facecorpus` instead: they convert arrays to the
dtypes these take (float64 positions, int64 triangles, float32 colours),
check shapes, and parse the JSON reports. Every function releases the GIL
while the Rust code runs.
"""

import os
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, "os.PathLike[str]"]
_Landmarks = Union[Dict[str, Tuple[float, float, float]], str]

class FacecorpusError(ValueError):
    """Input that facecorpus cannot read or process; the message names the
    file or array, the place in it, what was expected and what to do."""

def read_mesh(
    path: _Path,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint32], Optional[npt.NDArray[np.float32]], str]:
    """Reads a mesh: ``(V, 3)`` positions, ``(T, 3)`` triangles, ``(V, 3)``
    colours or None, and the reader's report as JSON text."""

def write_mesh(
    path: _Path,
    vertices: npt.NDArray[np.float64],
    triangles: npt.NDArray[np.int64],
    colours: Optional[npt.NDArray[np.float32]] = None,
) -> None:
    """Writes a mesh (.off, .obj, .ply or BJUT .txt, by the extension),
    atomically. Indices out of range and non-finite positions raise."""

def register(
    scan_vertices: npt.NDArray[np.float64],
    scan_triangles: npt.NDArray[np.int64],
    reference_vertices: npt.NDArray[np.float64],
    reference_triangles: npt.NDArray[np.int64],
    scan_landmarks: Optional[_Landmarks],
    reference_landmarks: _Landmarks,
    scan_colours: Optional[npt.NDArray[np.float32]],
    preset: str,
    model: Optional[str],
    model_prior: Optional[str],
    up: str,
    front: Optional[str],
    units: str,
    smooth_iterations: int,
    despike_iterations: int,
    face_check: bool,
    face_parts: bool,
    gates: bool,
    threads: Optional[int],
    scan_name: str,
    reference_name: str,
) -> Tuple[npt.NDArray[np.float64], str]:
    """Registers the reference onto the scan: the registered ``(V_ref, 3)``
    positions in the scan's frame and units (float32-rounded, as the
    command line writes them) and the report as JSON text. Landmarks are a
    dict of name to ``(x, y, z)`` in ``units``, or a landmark file's path."""

def detect(
    vertices: npt.NDArray[np.float64],
    triangles: npt.NDArray[np.int64],
    colours: Optional[npt.NDArray[np.float32]],
    model: Optional[str],
    up: str,
    front: Optional[str],
    units: str,
    face_check: bool,
    face_parts: bool,
    threads: Optional[int],
    name: str,
) -> Tuple[Dict[str, npt.NDArray[np.float64]], str]:
    """Detects the landmarks: name to ``(3,)`` position in the scan's frame
    and units, and the report as JSON text."""

def build(
    recipe: str,
    threads: Optional[int],
    progress: Optional[Callable[[str, int, int], Any]],
    cache: Optional[str],
    strict: bool,
) -> str:
    """Builds the corpus a recipe describes; the summary as JSON text.
    ``progress(phase, done, total)`` is called after every face, from the
    worker that finished it; its first exception is raised after the build."""

def model_file(path: _Path) -> str:
    """Checks the shape model that ``path`` names (a corpus folder, its
    ``model/`` or the ``.npz``) and returns the ``.npz``'s path."""

def landmark_names() -> List[str]:
    """The 16 landmark names, in the order of schemas/landmarks.md."""

def version() -> str:
    """The crate's version, which is the package's."""
