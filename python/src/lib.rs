//! `facecorpus._native`: the Rust half of the Python package.
//!
//! Thin bindings over the library's own entry points: the readers and
//! writers ([`facecorpus::io`]), one-scan registration and detection on
//! meshes handed over as arrays ([`facecorpus::single::register_meshes`],
//! [`facecorpus::single::detect_mesh`], the same code the command line
//! runs after reading its files), the build ([`facecorpus::pipeline::build`])
//! and the shape model's reader. The GIL is released while any of them
//! runs. Arrays arrive already contiguous and of the right dtype (the
//! Python half, `python/facecorpus/__init__.py`, converts them); reports
//! leave as JSON text, parsed there. Every library error becomes a
//! Python exception carrying the command line's message.

use facecorpus::frame::{Orientation, Units};
use facecorpus::io;
use facecorpus::landmarks::{LandmarkName, Landmarks};
use facecorpus::mesh::Mesh;
use facecorpus::pipeline::{self, BuildOptions, ProgressHook};
use facecorpus::single::{self, DetectSettings, LandmarkInput, MeshInput, RegisterSettings};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

pyo3::create_exception!(
    facecorpus,
    FacecorpusError,
    PyValueError,
    "Input that facecorpus cannot read or process; the message names the file or array, the place in it, what was expected and what to do."
);

/// The Python exception for a library error: a missing file is
/// `FileNotFoundError`, another I/O failure `OSError`, everything else
/// (a malformed file, input that cannot be processed) `FacecorpusError`.
fn py_err(e: facecorpus::Error) -> PyErr {
    let message = e.to_string();
    match &e {
        facecorpus::Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        facecorpus::Error::Io { .. } => PyOSError::new_err(message),
        _ => FacecorpusError::new_err(message),
    }
}

fn invalid(message: impl Into<String>) -> PyErr {
    FacecorpusError::new_err(message.into())
}

/// Runs `f` on `threads` worker threads (None: the global pool, one per
/// core), as the command line's `--threads` does; a count out of range is
/// refused by the build's own check ([`pipeline::thread_pool`]).
fn in_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    match threads {
        None => Ok(f()),
        Some(_) => pipeline::thread_pool(threads)
            .map(|pool| pool.install(f))
            .map_err(py_err),
    }
}

/// A mesh from `(V, 3)` positions, `(T, 3)` int64 triangles and optional
/// `(V, 3)` colours in [0, 1]; `name` names it in errors.
fn mesh_from(
    name: &str,
    vertices: &PyReadonlyArray2<'_, f64>,
    triangles: &PyReadonlyArray2<'_, i64>,
    colours: Option<&PyReadonlyArray2<'_, f32>>,
) -> PyResult<Mesh> {
    let v = vertices.as_array();
    if v.ncols() != 3 {
        return Err(invalid(format!(
            "{name}: expected vertices of shape (V, 3), found (V, {})",
            v.ncols()
        )));
    }
    let t = triangles.as_array();
    if t.ncols() != 3 {
        return Err(invalid(format!(
            "{name}: expected triangles of shape (T, 3), found (T, {})",
            t.ncols()
        )));
    }
    let positions = v.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
    let mut tris = Vec::with_capacity(t.nrows());
    for (k, r) in t.rows().into_iter().enumerate() {
        let mut tri = [0u32; 3];
        for (c, &i) in r.iter().enumerate() {
            tri[c] = u32::try_from(i).map_err(|_| {
                invalid(format!(
                    "{name}: triangle {k} [{}, {}, {}] has index {i}, expected 0 to {} (one of the vertices)",
                    r[0],
                    r[1],
                    r[2],
                    v.nrows().saturating_sub(1)
                ))
            })?;
        }
        tris.push(tri);
    }
    let mut mesh = Mesh::new(positions, tris);
    if let Some(c) = colours {
        let c = c.as_array();
        if c.ncols() != 3 {
            return Err(invalid(format!(
                "{name}: expected colours of shape (V, 3), found (V, {})",
                c.ncols()
            )));
        }
        mesh.colors = Some(c.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect());
    }
    mesh.validate(name).map_err(py_err)?;
    Ok(mesh)
}

/// A `(n, 3)` float64 array of points.
fn points_array<'py>(py: Python<'py>, points: &[[f64; 3]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = points.iter().flatten().copied().collect();
    Array2::from_shape_vec((points.len(), 3), flat)
        .expect("n points have 3 n coordinates")
        .into_pyarray(py)
}

/// Landmarks given as a landmark file's path or a dict of name to three
/// coordinates (in `units`); `name` names them in errors.
fn landmarks_from(what: &Bound<'_, PyAny>, units: Units, name: &str) -> PyResult<LandmarkInput> {
    if let Ok(d) = what.cast::<PyDict>() {
        let mut lm = Landmarks::new();
        for (k, v) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| invalid(format!("{name}: landmark names must be strings")))?;
            let n: LandmarkName = key.parse().map_err(|e| invalid(format!("{name}: {e}")))?;
            let p: (f64, f64, f64) = v.extract().map_err(|_| {
                invalid(format!(
                    "{name}: expected three coordinates for `{key}`, found {}",
                    v.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })?;
            let p = [p.0, p.1, p.2];
            if !p.iter().all(|c| c.is_finite()) {
                return Err(invalid(format!(
                    "{name}: `{key}` has a non-finite coordinate {p:?}"
                )));
            }
            lm.0.insert(n, p);
        }
        return Ok(LandmarkInput {
            landmarks: lm,
            units,
            name: PathBuf::from(name),
        });
    }
    let path: PathBuf = what.extract().map_err(|_| {
        invalid(format!(
            "{name}: expected a dict of landmark name to (x, y, z), or the path of a landmark file"
        ))
    })?;
    LandmarkInput::read(&path).map_err(py_err)
}

/// A mesh for Python: positions, triangles, colours or None, the reader's
/// report as JSON.
type MeshArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<u32>>,
    Option<Bound<'py, PyArray2<f32>>>,
    String,
);

/// Reads a mesh: `(positions, triangles, colours or None, report JSON)`.
#[pyfunction]
fn read_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<MeshArrays<'py>> {
    let (mesh, report) = py
        .detach(|| io::read_mesh_with_report(&path, None, &io::ReadOptions::default()))
        .map_err(py_err)?;
    let json = serde_json::to_string(&report).map_err(|e| invalid(e.to_string()))?;
    let tris: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let tris = Array2::from_shape_vec((mesh.triangles.len(), 3), tris)
        .expect("3 indices per triangle")
        .into_pyarray(py);
    let colours = mesh.colors.as_ref().map(|c| {
        let flat: Vec<f32> = c.iter().flatten().copied().collect();
        Array2::from_shape_vec((c.len(), 3), flat)
            .expect("3 channels per colour")
            .into_pyarray(py)
    });
    Ok((points_array(py, &mesh.positions), tris, colours, json))
}

/// Writes a mesh, its format from the name's extension.
#[pyfunction]
#[pyo3(signature = (path, vertices, triangles, colours=None))]
fn write_mesh(
    py: Python<'_>,
    path: PathBuf,
    vertices: PyReadonlyArray2<'_, f64>,
    triangles: PyReadonlyArray2<'_, i64>,
    colours: Option<PyReadonlyArray2<'_, f32>>,
) -> PyResult<()> {
    let mesh = mesh_from(
        &path.display().to_string(),
        &vertices,
        &triangles,
        colours.as_ref(),
    )?;
    py.detach(|| io::write_mesh(&path, &mesh)).map_err(py_err)
}

/// Registers the reference onto one scan: `(registered positions, report JSON)`.
#[pyfunction]
#[pyo3(signature = (
    scan_vertices, scan_triangles, reference_vertices, reference_triangles,
    scan_landmarks, reference_landmarks, scan_colours, preset, model, model_prior,
    up, front, units, smooth_iterations, despike_iterations, face_check, face_parts,
    gates, threads, scan_name, reference_name
))]
#[allow(clippy::too_many_arguments)]
fn register<'py>(
    py: Python<'py>,
    scan_vertices: PyReadonlyArray2<'py, f64>,
    scan_triangles: PyReadonlyArray2<'py, i64>,
    reference_vertices: PyReadonlyArray2<'py, f64>,
    reference_triangles: PyReadonlyArray2<'py, i64>,
    scan_landmarks: Option<Bound<'py, PyAny>>,
    reference_landmarks: Bound<'py, PyAny>,
    scan_colours: Option<PyReadonlyArray2<'py, f32>>,
    preset: &str,
    model: Option<PathBuf>,
    model_prior: Option<PathBuf>,
    up: &str,
    front: Option<&str>,
    units: &str,
    smooth_iterations: u32,
    despike_iterations: usize,
    face_check: bool,
    face_parts: bool,
    gates: bool,
    threads: Option<usize>,
    scan_name: &str,
    reference_name: &str,
) -> PyResult<(Bound<'py, PyArray2<f64>>, String)> {
    let t = Instant::now();
    let units: Units = units.parse().map_err(invalid)?;
    let params = facecorpus::register::RegisterParams::preset(preset)
        .ok_or_else(|| invalid(format!("preset must be thesis or default, not {preset}")))?;
    use facecorpus::limits;
    limits::count(
        "smooth_iterations",
        smooth_iterations.into(),
        0,
        limits::SMOOTH_ITERATIONS,
    )
    .map_err(|e| invalid(e.into_message()))?;
    limits::count(
        "despike_iterations",
        despike_iterations as u64,
        0,
        limits::DESPIKE_ITERATIONS,
    )
    .map_err(|e| invalid(e.into_message()))?;
    let settings = RegisterSettings {
        model,
        model_prior,
        orientation: Orientation::parse(up, front).map_err(|e| invalid(e.to_string()))?,
        units,
        params,
        ..RegisterSettings::command_line(
            smooth_iterations,
            despike_iterations,
            face_check,
            face_parts,
            gates,
        )
    };
    let scan = MeshInput {
        mesh: mesh_from(
            scan_name,
            &scan_vertices,
            &scan_triangles,
            scan_colours.as_ref(),
        )?,
        read: io::ReadReport::default(),
        name: PathBuf::from(scan_name),
    };
    let scan_landmarks = scan_landmarks
        .as_ref()
        .map(|l| landmarks_from(l, units, &format!("{scan_name} landmarks")))
        .transpose()?;
    let ms_ingest = t.elapsed().as_secs_f64() * 1e3;
    let reference = MeshInput {
        mesh: mesh_from(
            reference_name,
            &reference_vertices,
            &reference_triangles,
            None,
        )?,
        read: io::ReadReport::default(),
        name: PathBuf::from(reference_name),
    };
    let reference_landmarks = landmarks_from(
        &reference_landmarks,
        units,
        &format!("{reference_name} landmarks"),
    )?;
    let (mesh, report) = py
        .detach(|| {
            in_pool(threads, || {
                single::register_meshes(
                    scan,
                    scan_landmarks,
                    reference,
                    reference_landmarks,
                    &settings,
                    ms_ingest,
                )
            })
        })?
        .map_err(py_err)?;
    let json = serde_json::to_string(&report).map_err(|e| invalid(e.to_string()))?;
    Ok((points_array(py, &mesh.positions), json))
}

/// Detects the landmarks of one scan: `(dict of name to (3,) array, report JSON)`.
#[pyfunction]
#[pyo3(signature = (vertices, triangles, colours, model, up, front, units, face_check, face_parts, threads, name))]
#[allow(clippy::too_many_arguments)]
fn detect<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    triangles: PyReadonlyArray2<'py, i64>,
    colours: Option<PyReadonlyArray2<'py, f32>>,
    model: Option<PathBuf>,
    up: &str,
    front: Option<&str>,
    units: &str,
    face_check: bool,
    face_parts: bool,
    threads: Option<usize>,
    name: &str,
) -> PyResult<(Bound<'py, PyDict>, String)> {
    let settings = DetectSettings {
        model,
        orientation: Orientation::parse(up, front).map_err(|e| invalid(e.to_string()))?,
        units: units.parse().map_err(invalid)?,
        ..DetectSettings::command_line(face_check, face_parts)
    };
    let scan = MeshInput {
        mesh: mesh_from(name, &vertices, &triangles, colours.as_ref())?,
        read: io::ReadReport::default(),
        name: PathBuf::from(name),
    };
    let found = py
        .detach(|| in_pool(threads, || single::detect_mesh(scan, &settings)))?
        .map_err(py_err)?;
    let json = serde_json::to_string(&found.report()).map_err(|e| invalid(e.to_string()))?;
    let out = PyDict::new(py);
    for (n, p) in &found.landmarks.0 {
        out.set_item(n.as_str(), PyArray1::from_slice(py, p))?;
    }
    Ok((out, json))
}

/// Builds the corpus a recipe describes: the summary as JSON. `progress`,
/// when given, is called with `(phase, done, total)` after every face.
#[pyfunction]
#[pyo3(signature = (recipe, threads, progress, cache, strict))]
fn build(
    py: Python<'_>,
    recipe: PathBuf,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    cache: Option<PathBuf>,
    strict: bool,
) -> PyResult<String> {
    // `threads` is checked by the build itself (pipeline::thread_pool).
    let mut plan = facecorpus::recipe::Plan::load(&recipe).map_err(py_err)?;
    if let Some(c) = &cache {
        plan.set_cache(c).map_err(py_err)?;
    }
    // The callback's first exception, raised once the build is done (the
    // build cannot be stopped from inside it).
    let failed: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
    let hook = progress.map(|f| {
        let failed = failed.clone();
        ProgressHook(Arc::new(move |phase: &str, done: u64, total: u64| {
            Python::attach(|py| {
                if let Err(e) = f.call1(py, (phase, done, total)) {
                    let mut slot = failed.lock().unwrap_or_else(|p| p.into_inner());
                    if slot.is_none() {
                        *slot = Some(e);
                    }
                }
            })
        }))
    });
    let opts = BuildOptions {
        threads,
        strict,
        quiet: true,
        progress: hook,
        ..Default::default()
    };
    let summary = py
        .detach(|| pipeline::build(&plan, &opts))
        .map_err(py_err)?;
    if let Some(e) = failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return Err(e);
    }
    if strict && !summary.rejected.is_empty() {
        return Err(invalid(format!(
            "{} scan(s) rejected and strict is set: {}",
            summary.rejected.len(),
            summary
                .rejected
                .iter()
                .map(|(id, why)| format!("{id}: [{}] {why}", why.code.as_str()))
                .collect::<Vec<_>>()
                .join("; ")
        )));
    }
    serde_json::to_string(&summary).map_err(|e| invalid(e.to_string()))
}

/// Checks the shape model that `path` names (a corpus folder, its
/// `model/` or the `.npz`) as registration reads it, and returns the
/// `.npz`'s path.
#[pyfunction]
fn model_file(py: Python<'_>, path: PathBuf) -> PyResult<PathBuf> {
    let file = py
        .detach(|| facecorpus::shape_model::file::read(&path))
        .map_err(py_err)?;
    Ok(file.path)
}

/// The sixteen landmark names, in the order of schemas/landmarks.md.
#[pyfunction]
fn landmark_names() -> Vec<&'static str> {
    LandmarkName::ALL.iter().map(|n| n.as_str()).collect()
}

/// The crate's version (the package's, too).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FacecorpusError", m.py().get_type::<FacecorpusError>())?;
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(write_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(register, m)?)?;
    m.add_function(wrap_pyfunction!(detect, m)?)?;
    m.add_function(wrap_pyfunction!(build, m)?)?;
    m.add_function(wrap_pyfunction!(model_file, m)?)?;
    m.add_function(wrap_pyfunction!(landmark_names, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
