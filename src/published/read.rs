//! Reading a (frozen) corpus back: its manifest, its Parquet tables and
//! its meshes, into the plain rows that the data card, the figures and the
//! changelog work from. Column names and meanings are those of
//! `schemas/tables.md`; a missing table or column is an error that names
//! the file and the column.

use crate::corpus::shape::ModelInfo;
use crate::corpus::Manifest;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::shape_model::quality::Row;
use arrow::array::{Array, ArrayRef, Float64Array, RecordBatch, StringArray, UInt32Array};
use arrow::datatypes::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use std::path::{Path, PathBuf};

/// The record batches of one Parquet file, with typed column access.
pub struct Columns {
    path: PathBuf,
    batches: Vec<RecordBatch>,
}

fn pq_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(
        path.display().to_string(),
        format!("cannot read this Parquet table ({e}); rebuild the corpus"),
    )
}

impl Columns {
    /// Reads the columns `only` of the table at `path` (all when empty).
    pub fn read(path: &Path, only: &[&str]) -> Result<Columns> {
        let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| pq_err(path, e))?;
        if !only.is_empty() {
            let schema = b.schema().clone();
            let mut idx = Vec::new();
            for name in only {
                idx.push(schema.index_of(name).map_err(|_| missing(path, name))?);
            }
            let mask = ProjectionMask::roots(b.parquet_schema(), idx);
            b = b.with_projection(mask);
        }
        let reader = b.build().map_err(|e| pq_err(path, e))?;
        let mut batches = Vec::new();
        for batch in reader {
            batches.push(batch.map_err(|e| pq_err(path, e))?);
        }
        Ok(Columns {
            path: path.to_path_buf(),
            batches,
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.batches.iter().map(|b| b.num_rows()).sum()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the table has a column `name`.
    pub fn has(&self, name: &str) -> bool {
        self.batches
            .first()
            .is_some_and(|b| b.schema().index_of(name).is_ok())
    }

    fn arrays(&self, name: &str, to: &DataType) -> Result<Vec<ArrayRef>> {
        let mut out = Vec::new();
        for b in &self.batches {
            let col = b
                .column_by_name(name)
                .ok_or_else(|| missing(&self.path, name))?;
            let cast = arrow::compute::cast(col, to).map_err(|e| {
                Error::input(
                    self.path.display().to_string(),
                    format!("column `{name}` is not {to} ({e}); see schemas/tables.md"),
                )
            })?;
            out.push(cast);
        }
        Ok(out)
    }

    /// A string column (nulls as `None`).
    pub fn str(&self, name: &str) -> Result<Vec<Option<String>>> {
        let mut v = Vec::with_capacity(self.len());
        for a in self.arrays(name, &DataType::Utf8)? {
            let s = a
                .as_any()
                .downcast_ref::<StringArray>()
                .ok_or_else(|| missing(&self.path, name))?;
            v.extend((0..s.len()).map(|i| (!s.is_null(i)).then(|| s.value(i).to_string())));
        }
        Ok(v)
    }

    /// A non-null string column; nulls become empty strings.
    pub fn text(&self, name: &str) -> Result<Vec<String>> {
        Ok(self
            .str(name)?
            .into_iter()
            .map(Option::unwrap_or_default)
            .collect())
    }

    /// A numeric column as f64 (nulls as `None`).
    pub fn f64(&self, name: &str) -> Result<Vec<Option<f64>>> {
        let mut v = Vec::with_capacity(self.len());
        for a in self.arrays(name, &DataType::Float64)? {
            let s = a
                .as_any()
                .downcast_ref::<Float64Array>()
                .ok_or_else(|| missing(&self.path, name))?;
            v.extend((0..s.len()).map(|i| (!s.is_null(i)).then(|| s.value(i))));
        }
        Ok(v)
    }

    /// An integer column as u32 (nulls as `None`).
    pub fn u32(&self, name: &str) -> Result<Vec<Option<u32>>> {
        let mut v = Vec::with_capacity(self.len());
        for a in self.arrays(name, &DataType::UInt32)? {
            let s = a
                .as_any()
                .downcast_ref::<UInt32Array>()
                .ok_or_else(|| missing(&self.path, name))?;
            v.extend((0..s.len()).map(|i| (!s.is_null(i)).then(|| s.value(i))));
        }
        Ok(v)
    }
}

fn missing(path: &Path, name: &str) -> Error {
    Error::input(
        path.display().to_string(),
        format!("no column `{name}` (schemas/tables.md lists the columns); rebuild the corpus with this tool version"),
    )
}

/// One row of `faces.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceRow {
    /// Face id.
    pub face: String,
    /// Scan path relative to the input folder.
    pub source: String,
    /// blake3 of the scan.
    pub source_blake3: String,
    /// blake3 of its landmark file.
    pub landmarks_blake3: String,
    /// `train` or `test`.
    pub split: String,
    /// `ok` or `rejected`.
    pub status: String,
    /// Why it was rejected.
    pub reason: Option<String>,
    /// The stage it was rejected at (`reason_code`; `None` in corpora
    /// written before the column existed).
    pub reason_code: Option<String>,
    /// Scan vertices as read.
    pub input_vertices: Option<u32>,
    /// Landmarks used by the spline.
    pub landmarks_used: Option<u32>,
    /// Final surface distance: mean, median, p95, max (mm).
    pub distance: [Option<f64>; 4],
    /// Vertices the distance is taken over.
    pub distance_vertices: Option<u32>,
    /// Correspondence error against dense truth: mean, median, p95, max (mm).
    pub truth: [Option<f64>; 4],
    /// Vertices the truth error is taken over.
    pub truth_covered: Option<u32>,
}

impl FaceRow {
    /// Registered (not rejected).
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }
}

/// A registered landmark's distance to the scan's own landmark.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkError {
    /// Face id.
    pub face: String,
    /// Landmark name.
    pub landmark: String,
    /// Distance, mm.
    pub error_mm: f64,
}

/// One row of `iterations.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRow {
    /// Face id.
    pub face: String,
    /// Step number (0 = after the landmark TPS).
    pub step: u32,
    /// `tps`, `refit` or `icp`.
    pub phase: String,
    /// 1-based ICP iteration, 0 otherwise.
    pub icp_iteration: u32,
    /// Mean surface distance, mm.
    pub distance_mean: f64,
    /// Mean correspondence error against truth, mm.
    pub truth_mean: Option<f64>,
}

/// One row of `timings.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingRow {
    /// Face id.
    pub face: String,
    /// Stage name.
    pub stage: String,
    /// Wall time, ms.
    pub ms: f64,
}

/// What the release reads from a corpus folder.
pub struct Corpus {
    /// The folder.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// The manifest's bytes' blake3.
    pub manifest_blake3: String,
    /// `faces.parquet`.
    pub faces: Vec<FaceRow>,
    /// Registered landmarks' errors (rows of `landmarks.parquet` with a distance).
    pub landmark_errors: Vec<LandmarkError>,
    /// `iterations.parquet`.
    pub steps: Vec<StepRow>,
    /// `timings.parquet` (empty when absent).
    pub timings: Vec<TimingRow>,
}

/// Reads the manifest of the corpus in `dir`.
pub fn manifest(dir: &Path) -> Result<(Manifest, String)> {
    let p = dir.join("manifest.json");
    let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
    let m: Manifest = serde_json::from_slice(&bytes).map_err(|e| {
        Error::input(
            p.display().to_string(),
            format!("not a corpus manifest ({e}); rebuild the corpus"),
        )
    })?;
    Ok((m, blake3::hash(&bytes).to_hex().to_string()))
}

impl Corpus {
    /// Reads the corpus in `dir` (tables only; meshes on demand).
    pub fn read(dir: &Path) -> Result<Corpus> {
        let (manifest, manifest_blake3) = manifest(dir)?;
        let faces = face_rows(dir)?;
        let landmark_errors = landmark_errors(dir)?;
        let steps = step_rows(dir)?;
        let timings = timing_rows(dir)?;
        Ok(Corpus {
            dir: dir.to_path_buf(),
            manifest,
            manifest_blake3,
            faces,
            landmark_errors,
            steps,
            timings,
        })
    }

    /// The registered faces.
    pub fn ok_faces(&self) -> impl Iterator<Item = &FaceRow> {
        self.faces.iter().filter(|f| f.ok())
    }

    /// Whether any face has a correspondence error against dense truth.
    pub fn has_truth(&self) -> bool {
        self.faces.iter().any(|f| f.truth[0].is_some())
    }

    /// A mesh of the corpus (`average.off`, `reference.off`, `meshes/<id>.off`).
    pub fn mesh(&self, rel: &str) -> Result<Mesh> {
        crate::io::read_mesh(&self.dir.join(rel), None, &Default::default())
    }

    /// Per reference vertex, the mean over faces of its final distance to
    /// the scan surface (`shapes.parquet` `distance_mm`), and over how many
    /// faces; `None` where no face has one. Reads the table one row group at
    /// a time.
    pub fn vertex_mean_distance(&self, n_vertices: usize) -> Result<Vec<Option<f64>>> {
        let p = self.dir.join("shapes.parquet");
        let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
        let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| pq_err(&p, e))?;
        let schema = b.schema().clone();
        let iv = schema
            .index_of("vertex")
            .map_err(|_| missing(&p, "vertex"))?;
        let id = schema
            .index_of("distance_mm")
            .map_err(|_| missing(&p, "distance_mm"))?;
        let mask = ProjectionMask::roots(b.parquet_schema(), [iv, id]);
        let reader = b.with_projection(mask).build().map_err(|e| pq_err(&p, e))?;
        let mut sum = vec![0.0f64; n_vertices];
        let mut cnt = vec![0u32; n_vertices];
        for batch in reader {
            let batch = batch.map_err(|e| pq_err(&p, e))?;
            let c = Columns {
                path: p.clone(),
                batches: vec![batch],
            };
            let (v, d) = (c.u32("vertex")?, c.f64("distance_mm")?);
            for (v, d) in v.into_iter().zip(d) {
                if let (Some(v), Some(d)) = (v, d) {
                    if (v as usize) < n_vertices && d.is_finite() {
                        sum[v as usize] += d;
                        cnt[v as usize] += 1;
                    }
                }
            }
        }
        Ok(sum
            .into_iter()
            .zip(cnt)
            .map(|(s, c)| (c > 0).then(|| s / c as f64))
            .collect())
    }
}

/// The rows of `faces.parquet`.
fn face_rows(dir: &Path) -> Result<Vec<FaceRow>> {
    let fp = dir.join("faces.parquet");
    let t = Columns::read(&fp, &[])?;
    let n = t.len();
    let face = t.text("face")?;
    let source = t.text("source")?;
    let source_blake3 = t.text("source_blake3")?;
    let landmarks_blake3 = t.text("landmarks_blake3")?;
    let split = t.text("split")?;
    let status = t.text("status")?;
    let reason = t.str("reason")?;
    let reason_code = if t.has("reason_code") {
        t.str("reason_code")?
    } else {
        vec![None; n]
    };
    let input_vertices = t.u32("input_vertices")?;
    let landmarks_used = t.u32("landmarks_used")?;
    let dcols = [
        "distance_mean_mm",
        "distance_median_mm",
        "distance_p95_mm",
        "distance_max_mm",
    ];
    let tcols = [
        "truth_error_mean_mm",
        "truth_error_median_mm",
        "truth_error_p95_mm",
        "truth_error_max_mm",
    ];
    let d: Vec<Vec<Option<f64>>> = dcols.iter().map(|c| t.f64(c)).collect::<Result<_>>()?;
    let tr: Vec<Vec<Option<f64>>> = tcols.iter().map(|c| t.f64(c)).collect::<Result<_>>()?;
    let distance_vertices = t.u32("distance_vertices")?;
    let truth_covered = t.u32("truth_covered_vertices")?;
    let faces = (0..n)
        .map(|i| FaceRow {
            face: face[i].clone(),
            source: source[i].clone(),
            source_blake3: source_blake3[i].clone(),
            landmarks_blake3: landmarks_blake3[i].clone(),
            split: split[i].clone(),
            status: status[i].clone(),
            reason: reason[i].clone(),
            reason_code: reason_code[i].clone(),
            input_vertices: input_vertices[i],
            landmarks_used: landmarks_used[i],
            distance: [d[0][i], d[1][i], d[2][i], d[3][i]],
            distance_vertices: distance_vertices[i],
            truth: [tr[0][i], tr[1][i], tr[2][i], tr[3][i]],
            truth_covered: truth_covered[i],
        })
        .collect();
    Ok(faces)
}

/// The registered landmarks' errors of `landmarks.parquet` (none without it).
fn landmark_errors(dir: &Path) -> Result<Vec<LandmarkError>> {
    let mut landmark_errors = Vec::new();
    let lp = dir.join("landmarks.parquet");
    if lp.is_file() {
        let t = Columns::read(&lp, &["face", "landmark", "origin", "error_mm"])?;
        let (f, l, o, e) = (
            t.text("face")?,
            t.text("landmark")?,
            t.text("origin")?,
            t.f64("error_mm")?,
        );
        for i in 0..t.len() {
            if let (true, Some(err)) = (o[i] == "registered", e[i]) {
                landmark_errors.push(LandmarkError {
                    face: f[i].clone(),
                    landmark: l[i].clone(),
                    error_mm: err,
                });
            }
        }
    }
    Ok(landmark_errors)
}

/// The rows of `iterations.parquet` (none without it).
fn step_rows(dir: &Path) -> Result<Vec<StepRow>> {
    let mut steps = Vec::new();
    let ip = dir.join("iterations.parquet");
    if ip.is_file() {
        let t = Columns::read(
            &ip,
            &[
                "face",
                "step",
                "phase",
                "icp_iteration",
                "distance_mean_mm",
                "truth_error_mean_mm",
            ],
        )?;
        let (f, s, p, it) = (
            t.text("face")?,
            t.u32("step")?,
            t.text("phase")?,
            t.u32("icp_iteration")?,
        );
        let (dm, tm) = (t.f64("distance_mean_mm")?, t.f64("truth_error_mean_mm")?);
        for i in 0..t.len() {
            steps.push(StepRow {
                face: f[i].clone(),
                step: s[i].unwrap_or(0),
                phase: p[i].clone(),
                icp_iteration: it[i].unwrap_or(0),
                distance_mean: dm[i].unwrap_or(f64::NAN),
                truth_mean: tm[i],
            });
        }
    }
    Ok(steps)
}

/// The rows of `timings.parquet` (none without it).
fn timing_rows(dir: &Path) -> Result<Vec<TimingRow>> {
    let mut timings = Vec::new();
    let tp = dir.join("timings.parquet");
    if tp.is_file() {
        let t = Columns::read(&tp, &["face", "stage", "ms"])?;
        let (f, s, ms) = (t.text("face")?, t.text("stage")?, t.f64("ms")?);
        for i in 0..t.len() {
            timings.push(TimingRow {
                face: f[i].clone(),
                stage: s[i].clone(),
                ms: ms[i].unwrap_or(f64::NAN),
            });
        }
    }
    Ok(timings)
}

/// The face region (an index into [`crate::corpus::regions::REGIONS`]) of
/// each of the `n_vertices` reference vertices, from the corpus folder's
/// `regions.parquet`; `None` when the corpus has no regions (its reference
/// lacks the landmarks the rules need).
pub fn regions(dir: &Path, n_vertices: usize) -> Result<Option<Vec<u8>>> {
    use crate::corpus::regions::{index, REGIONS};
    let p = dir.join("regions.parquet");
    if !p.is_file() {
        return Ok(None);
    }
    let t = Columns::read(&p, &["vertex", "region"])?;
    let (v, r) = (t.u32("vertex")?, t.text("region")?);
    if v.len() != n_vertices {
        return Err(Error::input(
            p.display().to_string(),
            format!(
                "has {} rows, the reference {n_vertices} vertices; rebuild the corpus",
                v.len()
            ),
        ));
    }
    let mut labels = vec![(REGIONS.len() - 1) as u8; n_vertices];
    for (row, (v, r)) in v.iter().zip(&r).enumerate() {
        let (Some(v), Some(k)) = (v.filter(|v| (*v as usize) < n_vertices), index(r)) else {
            return Err(Error::input(
                format!("{} row {}", p.display(), row + 1),
                format!(
                    "vertex {v:?} region `{r}`: expected a reference vertex below {n_vertices} and one of {}; rebuild the corpus",
                    REGIONS.join(", ")
                ),
            ));
        };
        labels[v as usize] = k as u8;
    }
    Ok(Some(labels))
}

/// Reads `model/model.json` and `model/quality.parquet` of the corpus (or
/// frozen corpus) folder `dir`; `None` when it has no model.
pub fn model(dir: &Path) -> Result<Option<(ModelInfo, Vec<Row>)>> {
    use crate::corpus::shape::FILES;
    let info_path = dir.join(FILES[2]);
    if !info_path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&info_path).map_err(|e| Error::io(&info_path, e))?;
    let info: ModelInfo = serde_json::from_str(&text).map_err(|e| {
        Error::input(
            info_path.display().to_string(),
            format!("not a shape model description ({e}); rebuild the corpus"),
        )
    })?;
    let q = dir.join(FILES[1]);
    let t = Columns::read(&q, &[])?;
    let k = t.u32("components")?;
    let col = |n: &str| t.f64(n);
    let (var, exp, gm, gs, sm, ss) = (
        col("variance_mm2")?,
        col("explained")?,
        col("generalisation_mean_mm")?,
        col("generalisation_std_mm")?,
        col("specificity_mean_mm")?,
        col("specificity_std_mm")?,
    );
    let rows = (0..t.len())
        .map(|i| Row {
            components: k[i].unwrap_or(0) as usize,
            variance_mm2: var[i],
            explained: exp[i].unwrap_or(f64::NAN),
            generalisation_mean_mm: gm[i],
            generalisation_std_mm: gs[i],
            specificity_mean_mm: sm[i],
            specificity_std_mm: ss[i],
        })
        .collect();
    Ok(Some((info, rows)))
}
