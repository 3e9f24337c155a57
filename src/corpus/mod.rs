//! Writing the corpus: tables, meshes, the average face and the manifest.
//!
//! Layout of the output folder (schemas in `schemas/tables.md`):
//!
//! ```text
//! manifest.json        every file below with blake3 and size; recipe hash; inputs
//! faces.parquet        one row per scan (ok or rejected)
//! shapes.parquet       registered vertices: face, vertex, x, y, z (reference topology)
//! landmarks.parquet    file, detected and registered landmarks
//! landmark_accuracy.*  detected against file landmarks per landmark and split (.parquet, .md)
//! iterations.parquet   distance statistics after every registration step
//! reference.off        the reference face (canonical frame, mm)
//! regions.parquet      the face region of every reference vertex ([`regions`])
//! average.off          the mean registered face after similarity alignment
//! model/               the shape model: shape-model.npz, quality.parquet, model.json ([`shape`])
//! meshes/<id>.off      every registered face
//! features/<id>.parquet per-vertex features of every scan (features.export)
//! timings.parquet      wall time per face and stage (listed in build.json)
//! build.json           the tool version and the timings file's hash
//! .cache/              the stage cache
//! ```
//!
//! Everything is first written to `<output>/.staging/` and then swapped in
//! all or nothing ([`publish`]): a failure or an interruption leaves the
//! previous corpus whole, and the build replaces or deletes only files its
//! own last manifest lists (a user's files in the folder stay). The build
//! writes only into a folder it made ([`own::claim`]), holding its lock
//! ([`own::Lock`]); the stage cache makes the next build resume where the
//! last one stopped.
//!
//! Everything the manifest lists depends only on the inputs and the recipe
//! (never on the thread count or the clock), so a rebuild writes the same
//! bytes. Wall times vary between runs, so they live in `timings.parquet`,
//! outside the manifest. Faces are written one at a time in id order,
//! reading their positions back from the cache, so memory does not grow
//! with the corpus.

pub mod cache;
mod faces_table;
pub mod manifest;
pub mod own;
pub mod publish;
pub mod record;
pub mod regions;
pub mod shape;

use crate::error::{Error, Result};
use crate::geometry::tps;
use crate::io;
use crate::io::parquet::{Column, ParquetStream, Table};
use crate::mesh::{self, Mesh};
use crate::recipe::Plan;
use crate::register::Reference;
use cache::{Cache, StageKey};
use rayon::prelude::*;
use record::{FaceRecord, FaceSummary, STAGES};
use std::path::Path;

use manifest::entry;
pub use manifest::{FileEntry, Manifest};

fn opt(s: Option<crate::stats::Stats>, f: impl Fn(&crate::stats::Stats) -> f64) -> Option<f64> {
    s.as_ref().and_then(|s| s.get(f))
}

/// Per face and landmark, the distance between the detected and the file
/// landmark, for every face that has both.
pub fn landmark_errors(
    plan: &Plan,
    records: &[FaceRecord],
) -> Vec<crate::landmarks::eval::LandmarkError> {
    let mut out = Vec::new();
    for r in records {
        let Some(d) = &r.detected else { continue };
        out.extend(crate::landmarks::eval::face_errors(
            &r.input.id,
            r.split,
            variation(plan, &r.input.id),
            &d.landmarks,
            &r.file_landmarks,
        ));
    }
    out
}

/// The stress variation of face `id` ("" outside a stress benchmark).
fn variation(plan: &Plan, id: &str) -> &'static str {
    if plan.mode != crate::recipe::InputMode::Stress {
        return "";
    }
    crate::synth::stress::variation_of(id).map_or("", |v| v.as_str())
}

/// One registered face as [`write_corpus`] publishes it.
struct PublishedFace {
    /// Its mesh file (written), relative to the corpus.
    mesh_file: String,
    /// Its rows of `shapes.parquet`.
    rows: arrow::record_batch::RecordBatch,
    /// Its shape-model face, when the model is built.
    model: Option<shape::ModelFace>,
    /// Its positions aligned onto the reference (for the average).
    aligned: Vec<[f64; 3]>,
}

/// What every face's publishing shares ([`publish_face`]).
struct Publisher<'a> {
    plan: &'a Plan,
    cache: &'a Cache,
    reference: &'a Reference,
    /// The shape model's vertices.
    model_vertices: &'a [u32],
    /// The staging folder.
    out: &'a Path,
    /// The reference's OFF triangle lines.
    triangles: Vec<u8>,
}

/// Reads face `r`'s registered shape (cache key `key`), writes its mesh
/// (an OFF file with the reference's triangles) and makes its rows, model
/// face and aligned positions.
fn publish_face(p: &Publisher, r: &FaceRecord, key: &StageKey) -> Result<PublishedFace> {
    let (plan, cache, reference) = (p.plan, p.cache, p.reference);
    let (model_vertices, out, triangles) = (p.model_vertices, p.out, &p.triangles);
    let nv = reference.mesh.n_vertices();
    let shape: record::FaceShape = cache.get("register", key).ok_or_else(|| {
        Error::output(
            "cache",
            format!(
                "the registered face {} vanished from the cache; run the build again",
                r.input.id
            ),
        )
    })?;
    let positions = &shape.positions;
    let name = format!("meshes/{}.off", r.input.id);
    let rounded: Vec<[f64; 3]> = positions
        .iter()
        .map(|p| p.map(|c| c as f32 as f64))
        .collect();
    let bytes = io::off::to_bytes_with_triangles(&rounded, reference.mesh.n_triangles(), triangles);
    io::write_atomic(&out.join(&name), &bytes)?;
    let rows = Table::new()
        .col("face", Column::Str(vec![r.input.id.clone(); nv]))
        .col("vertex", Column::U32((0..nv as u32).collect()))
        .col(
            "x",
            Column::F32(positions.iter().map(|p| p[0] as f32).collect()),
        )
        .col(
            "y",
            Column::F32(positions.iter().map(|p| p[1] as f32).collect()),
        )
        .col(
            "z",
            Column::F32(positions.iter().map(|p| p[2] as f32).collect()),
        )
        .col(
            "distance_mm",
            Column::OptF32(
                shape
                    .distance
                    .iter()
                    .map(|d| (!d.is_nan()).then_some(*d))
                    .collect(),
            ),
        )
        .batch()?;
    let model = plan.shape_model.enabled.then(|| shape::ModelFace {
        id: r.input.id.clone(),
        split: r.split,
        positions: model_vertices
            .iter()
            .map(|&v| positions[v as usize].map(|c| c as f32 as f64))
            .collect(),
    });
    let t = tps::umeyama(positions, &reference.mesh.positions, None)?;
    let aligned = positions
        .iter()
        .map(|p| tps::apply_linear(&t, *p))
        .collect();
    Ok(PublishedFace {
        mesh_file: name,
        rows,
        model,
        aligned,
    })
}

/// Writes the corpus of `records` (in id order) to the plan's output
/// folder; says what became of the shape model. Everything is written to
/// the staging folder, one function per output, the manifest last, then
/// published ([`publish::publish`]).
pub fn write_corpus(
    plan: &Plan,
    cache: &Cache,
    reference: &Reference,
    records: &[FaceRecord],
) -> Result<shape::Outcome> {
    let target = &plan.output;
    let staging = target.join(publish::STAGING);
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
    }
    let out = &staging;
    std::fs::create_dir_all(out.join("meshes")).map_err(|e| Error::io(out, e))?;
    let mut files: Vec<String> = Vec::new();

    // Without the landmarks the rules need, there are no regions (the
    // scorer then reports the whole face only, and the shape model takes
    // every vertex).
    let labels = regions::label(&reference.mesh.positions, &reference.landmarks).ok();
    let nv = reference.mesh.n_vertices();
    let model_vertices = shape::model_vertices(&plan.shape_model, labels.as_deref(), nv);
    let publisher = Publisher {
        plan,
        cache,
        reference,
        model_vertices: &model_vertices,
        out,
        triangles: io::off::triangle_lines(&reference.mesh.triangles),
    };
    let written = write_faces(&publisher, records, &mut files)?;
    write_features(plan, cache, records, out, &mut files)?;
    write_reference(out, reference, labels.as_deref(), &mut files)?;
    write_average(out, reference, &written.sum, written.n_ok, &mut files)?;
    let model = shape::write(
        out,
        &plan.shape_model,
        &reference.mesh,
        &model_vertices,
        labels.is_some(),
        &written.model_faces,
    )?;
    drop(written.model_faces);
    if matches!(model, shape::Outcome::Built(_)) {
        files.extend(shape::FILES.iter().map(|f| f.to_string()));
    }

    let sums: Vec<Option<FaceSummary>> = records
        .iter()
        .map(|r| r.outcome.as_ref().ok().map(|(_, s)| s.clone()))
        .collect();
    faces_table::write(out, records, &sums)?;
    files.push("faces.parquet".into());
    write_landmarks_and_iterations(out, records, &sums, &mut files)?;
    let build_json = write_timings(out, records, &sums)?;
    write_accuracy(plan, out, records, &sums, &mut files)?;

    // The manifest, last.
    files.sort();
    let manifest = Manifest {
        tool: "facecorpus".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        name: plan.name.clone(),
        version: plan.version.clone(),
        recipe_blake3: plan.recipe_hash.clone(),
        register_preset: plan.preset.clone(),
        faces_ok: written.n_ok,
        faces_rejected: records.len() - written.n_ok,
        reference_vertices: nv,
        parameters: manifest::parameters(plan)?,
        inputs: manifest_inputs(plan, records)?,
        files: files
            .par_iter()
            .map(|f| entry(out, f))
            .collect::<Result<_>>()?,
    };
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| Error::output("manifest", e.to_string()))?;
    io::write_atomic(&out.join("manifest.json"), format!("{text}\n").as_bytes())?;
    let bj = serde_json::to_string_pretty(&build_json)
        .map_err(|e| Error::output("build.json", e.to_string()))?;
    io::write_atomic(&out.join("build.json"), format!("{bj}\n").as_bytes())?;
    let mut new = files;
    for f in ["timings.parquet", "build.json", "manifest.json"] {
        if staging.join(f).is_file() {
            new.push(f.to_string());
        }
    }
    publish::publish(&staging, target, &new)?;
    Ok(model)
}

/// The registered faces: what [`write_faces`] summed and kept for the
/// average face and the shape model.
struct Written {
    /// The shape model's faces.
    model_faces: Vec<shape::ModelFace>,
    /// The sum of the aligned positions (reference vertex order).
    sum: Vec<[f64; 3]>,
    /// Faces written.
    n_ok: usize,
}

/// `meshes/<id>.off` and `shapes.parquet`: the faces go in chunks; each
/// face's mesh file is written and its rows and aligned positions made in
/// parallel, then the rows are streamed and the average summed in face
/// order (so the bytes do not depend on the thread count), with no more
/// than a chunk's shapes in memory.
fn write_faces(
    publisher: &Publisher,
    records: &[FaceRecord],
    files: &mut Vec<String>,
) -> Result<Written> {
    let mut shapes = ParquetStream::new(&publisher.out.join("shapes.parquet"));
    let mut sum = vec![[0.0f64; 3]; publisher.reference.mesh.n_vertices()];
    let mut n_ok = 0usize;
    let mut model_faces: Vec<shape::ModelFace> = Vec::new();
    let ok: Vec<(&FaceRecord, &StageKey)> = records
        .iter()
        .filter_map(|r| r.outcome.as_ref().ok().map(|(k, _)| (r, k)))
        .collect();
    const CHUNK: usize = 16;
    for chunk in ok.chunks(CHUNK) {
        let done: Vec<Result<PublishedFace>> = chunk
            .par_iter()
            .map(|(r, key)| publish_face(publisher, r, key))
            .collect();
        for face in done {
            let face = face?;
            files.push(face.mesh_file);
            shapes.write(face.rows)?;
            if let Some(m) = face.model {
                model_faces.push(m);
            }
            for (s, p) in sum.iter_mut().zip(&face.aligned) {
                *s = mesh::add(*s, *p);
            }
            n_ok += 1;
        }
    }
    if shapes.finish()? {
        files.push("shapes.parquet".into());
    }
    Ok(Written {
        model_faces,
        sum,
        n_ok,
    })
}

/// `features/<id>.parquet`, when the recipe exports them.
fn write_features(
    plan: &Plan,
    cache: &Cache,
    records: &[FaceRecord],
    out: &Path,
    files: &mut Vec<String>,
) -> Result<()> {
    if plan.features.export {
        std::fs::create_dir_all(out.join("features")).map_err(|e| Error::io(out, e))?;
        for r in records {
            let (Ok(_), Some(key)) = (&r.outcome, &r.features_key) else {
                continue;
            };
            let art: record::FeatureArtefact = cache.get("features", key).ok_or_else(|| {
                Error::output(
                    "cache",
                    format!(
                        "the features of {} vanished from the cache; run the build again",
                        r.input.id
                    ),
                )
            })?;
            let name = format!("features/{}.parquet", r.input.id);
            let table = crate::geometry::features::feature_table(&art.features.expand()).batch();
            crate::io::parquet::write_parquet(&out.join(&name), [table])?;
            files.push(name);
        }
    }
    Ok(())
}

/// Positions rounded to f32, as every mesh of the corpus stores them.
fn f32_positions(p: &[[f64; 3]]) -> Vec<[f64; 3]> {
    p.iter().map(|q| q.map(|c| c as f32 as f64)).collect()
}

/// `reference.off`, and `regions.parquet` when the reference has regions.
fn write_reference(
    out: &Path,
    reference: &Reference,
    labels: Option<&[u8]>,
    files: &mut Vec<String>,
) -> Result<()> {
    io::write_mesh(
        &out.join("reference.off"),
        &Mesh::new(
            f32_positions(&reference.mesh.positions),
            reference.mesh.triangles.clone(),
        ),
    )?;
    files.push("reference.off".into());
    if let Some(labels) = labels {
        let t = Table::new()
            .col("vertex", Column::U32((0..labels.len() as u32).collect()))
            .col(
                "region",
                Column::Str(
                    labels
                        .iter()
                        .map(|&l| regions::REGIONS[l as usize].to_string())
                        .collect(),
                ),
            );
        crate::io::parquet::write_parquet(&out.join("regions.parquet"), [t.batch()])?;
        files.push("regions.parquet".into());
    }
    Ok(())
}

/// `average.off`: the mean of the `n_ok` aligned faces summed in `sum`.
fn write_average(
    out: &Path,
    reference: &Reference,
    sum: &[[f64; 3]],
    n_ok: usize,
    files: &mut Vec<String>,
) -> Result<()> {
    if n_ok > 0 {
        let avg: Vec<[f64; 3]> = sum
            .iter()
            .map(|s| mesh::scale(*s, 1.0 / n_ok as f64))
            .collect();
        io::write_mesh(
            &out.join("average.off"),
            &Mesh::new(f32_positions(&avg), reference.mesh.triangles.clone()),
        )?;
        files.push("average.off".into());
    }
    Ok(())
}

/// `landmarks.parquet` (file, detected and registered landmarks) and
/// `iterations.parquet` (every registration step's distances), of the
/// registered faces.
fn write_landmarks_and_iterations(
    out: &Path,
    records: &[FaceRecord],
    sums: &[Option<FaceSummary>],
    files: &mut Vec<String>,
) -> Result<()> {
    let (mut lf, mut ln, mut lo, mut lx, mut ly, mut lz, mut le) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let (mut i_face, mut i_step, mut i_phase, mut i_iter) = (vec![], vec![], vec![], vec![]);
    let mut i_s: [Vec<Option<f64>>; 4] = Default::default();
    let mut i_n: Vec<u32> = Vec::new();
    let mut i_t: [Vec<Option<f64>>; 4] = Default::default();
    let mut i_r: [Vec<Option<u32>>; 5] = Default::default();
    for (r, s) in records.iter().zip(sums) {
        let Some(s) = s else { continue };
        let empty = crate::anatomy::Landmarks::new();
        let detected = s.detected.as_ref().map_or(&empty, |d| &d.landmarks);
        for (origin, set) in [
            ("file", &s.scan_landmarks),
            ("detected", detected),
            ("registered", &s.registered_landmarks),
        ] {
            for (name, p) in &set.0 {
                lf.push(r.input.id.clone());
                ln.push(name.as_str().to_string());
                lo.push(origin.to_string());
                lx.push(p[0]);
                ly.push(p[1]);
                lz.push(p[2]);
                // Errors against the file (ground truth); the registered
                // ones against the detected landmarks when there is no file.
                let truth = s.scan_landmarks.get(*name).or(if origin == "registered" {
                    detected.get(*name)
                } else {
                    None
                });
                le.push(match origin {
                    "file" => None,
                    _ => truth.map(|q| mesh::dist(*p, q)),
                });
            }
        }
        for (k, st) in s.steps.iter().enumerate() {
            i_face.push(r.input.id.clone());
            i_step.push(k as u32);
            i_phase.push(st.phase.clone());
            i_iter.push(st.iteration);
            i_n.push(st.surface.n);
            let sv = [
                st.surface.mean,
                st.surface.median,
                st.surface.p95,
                st.surface.max,
            ];
            for q in 0..4 {
                i_s[q].push((!st.surface.is_empty()).then_some(sv[q]));
                i_t[q].push(opt(st.truth, |t| [t.mean, t.median, t.p95, t.max][q]));
            }
            let rv = st
                .rays
                .map(|c| [c.ray_hits, c.misses, c.refused, c.nearest, c.stayed]);
            for q in 0..5 {
                i_r[q].push(rv.map(|v| v[q]));
            }
        }
    }
    if !lf.is_empty() {
        let t = Table::new()
            .col("face", Column::Str(lf))
            .col("landmark", Column::Str(ln))
            .col("origin", Column::Str(lo))
            .col("x", Column::F64(lx))
            .col("y", Column::F64(ly))
            .col("z", Column::F64(lz))
            .col("error_mm", Column::OptF64(le))
            .batch();
        crate::io::parquet::write_parquet(&out.join("landmarks.parquet"), [t])?;
        files.push("landmarks.parquet".into());
        let [s0, s1, s2, s3] = i_s;
        let [t0, t1, t2, t3] = i_t;
        let [r0, r1, r2, r3, r4] = i_r;
        let t = Table::new()
            .col("face", Column::Str(i_face))
            .col("step", Column::U32(i_step))
            .col("phase", Column::Str(i_phase))
            .col("icp_iteration", Column::U32(i_iter))
            .col("distance_mean_mm", Column::OptF64(s0))
            .col("distance_median_mm", Column::OptF64(s1))
            .col("distance_p95_mm", Column::OptF64(s2))
            .col("distance_max_mm", Column::OptF64(s3))
            .col("distance_vertices", Column::U32(i_n))
            .col("truth_error_mean_mm", Column::OptF64(t0))
            .col("truth_error_median_mm", Column::OptF64(t1))
            .col("truth_error_p95_mm", Column::OptF64(t2))
            .col("truth_error_max_mm", Column::OptF64(t3))
            .col("ray_hits", Column::OptU32(r0))
            .col("ray_misses", Column::OptU32(r1))
            .col("ray_refused", Column::OptU32(r2))
            .col("ray_nearest_fallbacks", Column::OptU32(r3))
            .col("ray_stayed", Column::OptU32(r4))
            .batch();
        crate::io::parquet::write_parquet(&out.join("iterations.parquet"), [t])?;
        files.push("iterations.parquet".into());
    }
    Ok(())
}

/// `timings.parquet` (outside the manifest: wall times vary between
/// runs), and the `build.json` that names it.
fn write_timings(
    out: &Path,
    records: &[FaceRecord],
    sums: &[Option<FaceSummary>],
) -> Result<serde_json::Value> {
    let (mut tf, mut ts, mut tm) = (vec![], vec![], vec![]);
    for (r, s) in records.iter().zip(sums) {
        if s.is_none() {
            continue;
        }
        for st in STAGES {
            if let Some(t) = r.ms.iter().find(|t| t.stage == st) {
                tf.push(r.input.id.clone());
                ts.push(st.to_string());
                tm.push(t.ms);
            }
        }
    }
    let mut build_json = serde_json::json!({
        "tool": "facecorpus",
        "tool_version": env!("CARGO_PKG_VERSION"),
    });
    if !tf.is_empty() {
        let t = Table::new()
            .col("face", Column::Str(tf))
            .col("stage", Column::Str(ts))
            .col("ms", Column::F64(tm))
            .batch();
        crate::io::parquet::write_parquet(&out.join("timings.parquet"), [t])?;
        build_json["timings"] = serde_json::to_value(entry(out, "timings.parquet")?)
            .map_err(|e| Error::output("build.json", e.to_string()))?;
    }
    Ok(build_json)
}

/// `landmark_accuracy.parquet` and `.md`: detected against file
/// landmarks, every face that had both (also those the sanity check
/// rejected); with the stress benchmark, `variation_summary.parquet`.
fn write_accuracy(
    plan: &Plan,
    out: &Path,
    records: &[FaceRecord],
    sums: &[Option<FaceSummary>],
    files: &mut Vec<String>,
) -> Result<()> {
    let errors = landmark_errors(plan, records);
    if !errors.is_empty() {
        let rows = crate::landmarks::eval::accuracy(&errors);
        crate::io::parquet::write_parquet(
            &out.join("landmark_accuracy.parquet"),
            [crate::landmarks::eval::accuracy_table(&rows).batch()],
        )?;
        files.push("landmark_accuracy.parquet".into());
        let n_faces = errors
            .iter()
            .map(|e| e.face.as_str())
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        let md = if plan.mode == crate::recipe::InputMode::Stress {
            // Per variation: the faces, their registration and the
            // correspondence error against the truth.
            let outcomes: Vec<crate::landmarks::eval::FaceOutcome> = records
                .iter()
                .zip(sums)
                .map(|(r, s)| crate::landmarks::eval::FaceOutcome {
                    face: r.input.id.clone(),
                    variation: variation(plan, &r.input.id).into(),
                    registered: s.is_some(),
                    correspondence_mm: faces_table::last_step(s)
                        .and_then(|st| opt(st.truth, |t| t.mean)),
                })
                .collect();
            let summary = crate::landmarks::eval::variation_summary(&errors, &outcomes);
            crate::io::parquet::write_parquet(
                &out.join("variation_summary.parquet"),
                [crate::landmarks::eval::variation_table(&summary).batch()],
            )?;
            files.push("variation_summary.parquet".into());
            format!(
                "# Stress benchmark {} {}\n\nDetected landmarks against the true ones on {} held-out faces, {} per variation; each variation changes one thing against the training conditions (baseline). A side is swapped when a sided landmark lies nearer the other side's truth than its own. The correspondence error is each registered face's mean distance to its dense truth, averaged over the faces (`variation_summary.parquet`).\n\n{}\nEvery row (`landmark_accuracy.parquet`):\n\n{}",
                plan.name,
                plan.version,
                n_faces,
                plan.stress.faces,
                crate::landmarks::eval::stress_markdown(&summary, &rows),
                crate::landmarks::eval::accuracy_markdown(&rows)
            )
        } else {
            format!(
                "# Landmark accuracy of {} {}\n\nDetected landmarks against the scans' landmark files, {} faces (thesis tables 3.1 and 4.2; the last column is the thesis's mean).\n\n{}",
                plan.name,
                plan.version,
                n_faces,
                crate::landmarks::eval::accuracy_markdown(&rows)
            )
        };
        io::write_atomic(&out.join("landmark_accuracy.md"), md.as_bytes())?;
        files.push("landmark_accuracy.md".into());
    }
    Ok(())
}

/// Every input of the corpus for its manifest: each face's scan, landmark
/// and truth files (hashed in parallel, listed in face order), the
/// landmark model, the reference.
fn manifest_inputs(plan: &Plan, records: &[FaceRecord]) -> Result<Vec<FileEntry>> {
    let rel = |p: &Path| {
        p.strip_prefix(&plan.folder)
            .unwrap_or(p)
            .to_string_lossy()
            .replace('\\', "/")
    };
    let per_face: Vec<Vec<FileEntry>> = records
        .par_iter()
        .map(|r| {
            let mut v = vec![FileEntry {
                path: r.input.rel.clone(),
                blake3: r.source_blake3.clone(),
                size: std::fs::metadata(&r.input.path)
                    .map(|m| m.len())
                    .unwrap_or(0),
            }];
            for extra in std::iter::once(&r.input.landmarks).chain(r.input.truth.as_ref()) {
                if let Ok(bytes) = std::fs::read(extra) {
                    v.push(FileEntry {
                        path: rel(extra),
                        blake3: blake3::hash(&bytes).to_hex().to_string(),
                        size: bytes.len() as u64,
                    });
                }
            }
            v
        })
        .collect();
    let mut inputs: Vec<FileEntry> = per_face.into_iter().flatten().collect();
    if plan.detects() && plan.trained && plan.model.is_file() {
        let bytes = std::fs::read(&plan.model).map_err(|e| Error::io(&plan.model, e))?;
        inputs.push(FileEntry {
            path: format!(
                "model:{}",
                plan.model
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ),
            blake3: blake3::hash(&bytes).to_hex().to_string(),
            size: bytes.len() as u64,
        });
    }
    for p in [&plan.reference_mesh, &plan.reference_landmarks] {
        let bytes = std::fs::read(p).map_err(|e| Error::io(p, e))?;
        inputs.push(FileEntry {
            path: format!(
                "reference:{}",
                p.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ),
            blake3: blake3::hash(&bytes).to_hex().to_string(),
            size: bytes.len() as u64,
        });
    }
    Ok(inputs)
}
