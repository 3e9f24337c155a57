//! Scoring a method's output against a corpus or a release: the benchmark's
//! protocol, computed the same way for everyone
//! (`build-corpus score TARGET --submission DIR --task T`).
//!
//! The corpus's registered faces and landmark files are the reference
//! answers. A submission folder holds one file (or two) per scored face,
//! named by the face id (`faces.parquet`'s `face`):
//!
//! - **correspondence**: `<face>.off|.obj|.ply|.stl`, a mesh in the
//!   reference's topology (the method's registration of that face's scan,
//!   same vertex count and order as `reference.off`). Error per vertex: the
//!   distance to the corpus's registered vertex, over the vertices that lie
//!   over the scan (`shapes.parquet`'s `distance_mm` not null).
//! - **landmarks**: `<face>.landmarks.json` (`schemas/landmarks.md`).
//!   Error per landmark: the distance to the scan's landmark file's point,
//!   per landmark as in the accuracy tables.
//! - **reconstruction**: a mesh in any topology plus `<face>.landmarks.json`
//!   on it. The mesh is aligned to the face by its landmarks (similarity by
//!   default, or rigid), then the distance from every registered vertex that
//!   lies over the scan and is in a face region (not `other`) to the
//!   aligned mesh's surface is measured, as the NoW benchmark measures
//!   scan-to-mesh distance; the registered face stands for the scan.
//!
//! Submissions are in the corpus frame (canonical, millimetres, as in
//! `shapes.parquet`) or, with `--frame input`, in the scans' own frame and
//! units as the recipe declared them (or as the frame search found them).
//! The result ([`Score`]) names the target's version and manifest hash,
//! and its JSON and Markdown are the same bytes for the same inputs,
//! whatever the thread count.

use crate::corpus::regions;
use crate::error::{Error, Result};
use crate::frame::{FrameTransform, SignedAxis};
use crate::landmarks::{LandmarkName, Landmarks};
use crate::mesh::{self, Mesh};
use crate::release::read::{self, Columns};
use crate::release::stats;
use arrow::array::{Array, Float32Array, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a submission is scored on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Meshes in the reference topology against the registered faces.
    Correspondence,
    /// Landmark files against the scans' landmark files.
    Landmarks,
    /// Meshes of any topology, aligned by landmarks, against the faces.
    Reconstruction,
}

impl std::str::FromStr for Task {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "correspondence" => Ok(Task::Correspondence),
            "landmarks" => Ok(Task::Landmarks),
            "reconstruction" => Ok(Task::Reconstruction),
            _ => Err(format!(
                "unknown task `{s}`: expected correspondence, landmarks or reconstruction"
            )),
        }
    }
}

impl Task {
    /// The task's name as on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Task::Correspondence => "correspondence",
            Task::Landmarks => "landmarks",
            Task::Reconstruction => "reconstruction",
        }
    }
}

/// The frame the submission's coordinates are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SubmissionFrame {
    /// The corpus frame: canonical axes, millimetres.
    Corpus,
    /// Each scan's own frame and units, as the build read it.
    Input,
}

impl std::str::FromStr for SubmissionFrame {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "corpus" => Ok(SubmissionFrame::Corpus),
            "input" => Ok(SubmissionFrame::Input),
            _ => Err(format!("unknown frame `{s}`: expected corpus or input")),
        }
    }
}

/// How a reconstruction is aligned to the face by its landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Alignment {
    /// Rotation, translation and one scale (Umeyama).
    Similarity,
    /// Rotation and translation only.
    Rigid,
}

impl std::str::FromStr for Alignment {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "similarity" => Ok(Alignment::Similarity),
            "rigid" => Ok(Alignment::Rigid),
            _ => Err(format!(
                "unknown alignment `{s}`: expected similarity or rigid"
            )),
        }
    }
}

/// Which faces are scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// The test split (the default).
    Test,
    /// The train split.
    Train,
    /// Every registered face.
    All,
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "test" => Ok(Split::Test),
            "train" => Ok(Split::Train),
            "all" => Ok(Split::All),
            _ => Err(format!("unknown split `{s}`: expected test, train or all")),
        }
    }
}

impl Split {
    fn takes(self, split: &str) -> bool {
        match self {
            Split::Test => split == "test",
            Split::Train => split == "train",
            Split::All => true,
        }
    }
}

/// A scoring request.
#[derive(Debug, Clone)]
pub struct Request {
    /// A release folder (`manifest.json` and `corpus/`) or a corpus folder.
    pub target: PathBuf,
    /// The submission folder.
    pub submission: PathBuf,
    /// What is scored.
    pub task: Task,
    /// Which faces.
    pub split: Split,
    /// The frame the submission is in.
    pub frame: SubmissionFrame,
    /// The alignment of reconstructions.
    pub alignment: Alignment,
    /// The sealed folder of a release with a withheld test split (default:
    /// `X.Y.Z.sealed` beside the release).
    pub sealed: Option<PathBuf>,
    /// Correspondence: score against the meshes of this folder (one
    /// `<face>.off` per face in the reference's topology, in the
    /// submission's frame, such as the dense truth of a synthetic corpus)
    /// instead of the corpus's registered faces. The vertices scored are
    /// still those that lie over the scan.
    pub truth: Option<PathBuf>,
}

/// What was scored against.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TargetInfo {
    /// `release` or `corpus`.
    pub kind: String,
    /// The corpus name.
    pub name: String,
    /// The release's version (or the corpus's).
    pub version: String,
    /// blake3 of the release's (or the corpus's) `manifest.json`.
    pub manifest_blake3: String,
}

/// Error statistics over a set of distances (mm).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct ErrorStats {
    /// How many distances.
    pub n: usize,
    /// Mean (mm).
    pub mean_mm: f64,
    /// Median (mm; interpolated between order statistics).
    pub median_mm: f64,
    /// 95th percentile (mm; interpolated).
    pub p95_mm: f64,
    /// Largest (mm).
    pub max_mm: f64,
    /// Share within 1 mm.
    pub within_1mm: f64,
    /// Share within 2 mm.
    pub within_2mm: f64,
    /// Share within 5 mm.
    pub within_5mm: f64,
}

impl ErrorStats {
    /// The statistics of the finite values of `d`; `None` when there are none.
    pub fn of(d: &[f64]) -> Option<ErrorStats> {
        let s = stats::summary(d.iter().copied())?;
        Some(ErrorStats {
            n: s.n,
            mean_mm: s.mean,
            median_mm: s.median,
            p95_mm: s.p95,
            max_mm: s.max,
            within_1mm: stats::share_within(d, 1.0),
            within_2mm: stats::share_within(d, 2.0),
            within_5mm: stats::share_within(d, 5.0),
        })
    }
}

/// The errors of one region of the reference.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RegionScore {
    /// The region ([`regions::REGIONS`]).
    pub region: String,
    /// Its errors, pooled over the faces.
    pub errors: ErrorStats,
}

/// The errors of one landmark over the faces.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LandmarkScore {
    /// The landmark's name.
    pub landmark: String,
    /// Faces scored on it (ground truth and submission both give it).
    pub n: usize,
    /// Faces whose ground truth has it but the submission does not.
    pub missing: usize,
    /// Mean error (mm).
    pub mean_mm: f64,
    /// Population standard deviation (mm).
    pub std_mm: f64,
    /// Largest error (mm).
    pub max_mm: f64,
    /// Share of faces within 10 mm.
    pub within_10mm: f64,
    /// Share of faces within 20 mm.
    pub within_20mm: f64,
}

/// One face's result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FaceScore {
    /// The face id.
    pub face: String,
    /// The submission file scored (relative to the submission folder).
    pub file: String,
    /// Its errors.
    pub errors: ErrorStats,
}

/// A submission's score.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Score {
    /// Always "facecorpus".
    pub tool: String,
    /// The tool version that scored.
    pub tool_version: String,
    /// The task.
    pub task: Task,
    /// What was scored against.
    pub target: TargetInfo,
    /// Which faces.
    pub split: Split,
    /// The submission's frame.
    pub frame: SubmissionFrame,
    /// The alignment (reconstruction only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alignment: Option<Alignment>,
    /// What the submission was scored against: `corpus` (its registered
    /// faces or landmark files) or `truth` (the meshes of [`Request::truth`]).
    pub against: String,
    /// Every distance of every face, pooled.
    pub overall: ErrorStats,
    /// Per face region (correspondence and reconstruction, when the corpus
    /// has `regions.parquet`).
    pub regions: Vec<RegionScore>,
    /// Per landmark (landmarks task).
    pub landmarks: Vec<LandmarkScore>,
    /// Per face, in id order.
    pub faces: Vec<FaceScore>,
}

/// A located target: where its corpus and its answers are, and what it is.
struct Target {
    info: TargetInfo,
    /// The corpus folder (faces, manifest, reference, regions).
    corpus: PathBuf,
    /// The table of registered shapes, one row group per face.
    shapes: PathBuf,
    /// The landmarks table.
    landmarks: PathBuf,
    /// Whose row groups `shapes` holds: every registered face, or only the
    /// train split's (a release whose test split is withheld, without its
    /// sealed part).
    train_only: bool,
}

fn locate(dir: &Path, split: Split, sealed: Option<&Path>) -> Result<Target> {
    let inner = dir.join("corpus");
    if inner.join("manifest.json").is_file() && dir.join("manifest.json").is_file() {
        let p = dir.join("manifest.json");
        let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
        let m: crate::release::ReleaseManifest = serde_json::from_slice(&bytes).map_err(|e| {
            Error::invalid(
                p.display().to_string(),
                format!("not a release manifest ({e}); give a release folder or a corpus folder"),
            )
        })?;
        let info = TargetInfo {
            kind: "release".into(),
            name: m.name.clone(),
            version: m.version.clone(),
            manifest_blake3: blake3::hash(&bytes).to_hex().to_string(),
        };
        let Some(expected) = &m.sealed_manifest_blake3 else {
            return Ok(Target {
                info,
                shapes: inner.join("shapes.parquet"),
                landmarks: inner.join("landmarks.parquet"),
                corpus: inner,
                train_only: false,
            });
        };
        let sdir = sealed.map_or_else(|| crate::release::sealed_dir(dir), Path::to_path_buf);
        if sdir.is_dir() {
            crate::release::read_sealed(dir, &sdir, expected)?;
            return Ok(Target {
                info,
                shapes: sdir.join("corpus/shapes.parquet"),
                landmarks: sdir.join("corpus/landmarks.parquet"),
                corpus: inner,
                train_only: false,
            });
        }
        if split == Split::Train {
            return Ok(Target {
                info,
                shapes: dir.join("data/shapes/train.parquet"),
                landmarks: dir.join("data/landmarks/train.parquet"),
                corpus: inner,
                train_only: true,
            });
        }
        return Err(Error::invalid(
            dir.display().to_string(),
            format!(
                "release {} withholds its test split's answers and its sealed part is not at {}: give --sealed DIR (the {}{} folder, kept by whoever made the release), or score --split train",
                m.version,
                sdir.display(),
                m.version,
                crate::release::SEALED_SUFFIX
            ),
        ));
    }
    if !dir.join("manifest.json").is_file() {
        return Err(Error::invalid(
            dir.display().to_string(),
            "no manifest.json here: give a release folder (releases/X.Y.Z) or a corpus folder ([corpus] output)",
        ));
    }
    let (m, h) = read::manifest(dir)?;
    Ok(Target {
        info: TargetInfo {
            kind: "corpus".into(),
            name: m.name,
            version: m.version,
            manifest_blake3: h,
        },
        corpus: dir.to_path_buf(),
        shapes: dir.join("shapes.parquet"),
        landmarks: dir.join("landmarks.parquet"),
        train_only: false,
    })
}

/// One registered face of the corpus, in `faces.parquet` order.
struct Face {
    id: String,
    /// Its index among the registered faces (its row group in `shapes.parquet`).
    ok_index: usize,
    frame: FrameTransform,
}

/// Extensions a submitted mesh may have, in the order they are looked for.
const MESH_EXTENSIONS: [&str; 4] = ["off", "obj", "ply", "stl"];

/// The faces to score, with the transform from each one's input frame;
/// `train_only`: the shapes table holds only the train split's faces.
fn faces(corpus: &Path, split: Split, train_only: bool) -> Result<Vec<Face>> {
    let fp = corpus.join("faces.parquet");
    let t = Columns::read(&fp, &[])?;
    let (id, sp, status) = (t.text("face")?, t.text("split")?, t.text("status")?);
    let found = if t.has("frame") {
        t.str("frame")?
    } else {
        vec![None; t.len()]
    };
    let (m, _) = read::manifest(corpus)?;
    let input = &m.parameters["input"];
    let rows: Option<[[f64; 3]; 3]> = serde_json::from_value(input["frame_rows"].clone()).ok();
    let mm = input["mm_per_unit"].as_f64().unwrap_or(1.0);
    let declared = FrameTransform {
        rows: rows.unwrap_or(FrameTransform::identity().rows),
        mm_per_unit: mm,
    };
    let mut out = Vec::new();
    let mut ok_index = 0;
    for i in 0..t.len() {
        if status[i] != "ok" || (train_only && sp[i] != "train") {
            continue;
        }
        if split.takes(&sp[i]) {
            let frame = match &found[i] {
                Some(f) => frame_of(f, mm).map_err(|e| {
                    Error::invalid(fp.display().to_string(), format!("face {}: {e}", id[i]))
                })?,
                None => declared,
            };
            out.push(Face {
                id: id[i].clone(),
                ok_index,
                frame,
            });
        }
        ok_index += 1;
    }
    if out.is_empty() {
        return Err(Error::invalid(
            fp.display().to_string(),
            format!(
                "no registered face in the {} split: nothing to score (try --split all)",
                serde_json::to_value(split)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default()
            ),
        ));
    }
    Ok(out)
}

/// The transform of a found frame written `up/front` (`faces.parquet`'s `frame`).
fn frame_of(s: &str, mm: f64) -> std::result::Result<FrameTransform, String> {
    let (u, f) = s
        .split_once('/')
        .ok_or_else(|| format!("frame `{s}` is not up/front"))?;
    let up: SignedAxis = u.parse()?;
    let front: SignedAxis = f.parse()?;
    FrameTransform::new(up, front, mm)
}

/// The registered vertices of the `k`-th registered face and which lie
/// over the scan.
fn shape(p: &Path, k: usize, id: &str) -> Result<(Vec<[f64; 3]>, Vec<bool>)> {
    let bad = |m: String| Error::invalid(p.display().to_string(), m);
    let f = std::fs::File::open(p).map_err(|e| Error::io(p, e))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| {
        bad(format!(
            "cannot read this Parquet table ({e}); rebuild the corpus"
        ))
    })?;
    if k >= b.metadata().num_row_groups() {
        return Err(bad(format!(
            "has {} row groups, but face {id} is registered face {}; rebuild the corpus",
            b.metadata().num_row_groups(),
            k + 1
        )));
    }
    let schema = b.schema().clone();
    let names = ["face", "x", "y", "z", "distance_mm"];
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            schema
                .index_of(n)
                .map_err(|_| bad(format!("no column `{n}` (schemas/tables.md)")))
        })
        .collect::<Result<_>>()?;
    let mask = ProjectionMask::roots(b.parquet_schema(), idx);
    let reader = b
        .with_row_groups(vec![k])
        .with_projection(mask)
        .build()
        .map_err(|e| bad(e.to_string()))?;
    let (mut pos, mut over) = (Vec::new(), Vec::new());
    for batch in reader {
        let batch = batch.map_err(|e| bad(e.to_string()))?;
        let col = |n: &str| batch.column_by_name(n).cloned();
        let faces = col("face")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned())
            .ok_or_else(|| bad("column `face` is not a string".into()))?;
        if faces.len() > 0 && faces.value(0) != id {
            return Err(bad(format!(
                "row group {k} holds face {}, not {id}; rebuild the corpus",
                faces.value(0)
            )));
        }
        let f32s: Vec<Float32Array> = ["x", "y", "z", "distance_mm"]
            .iter()
            .map(|n| {
                col(n)
                    .and_then(|c| c.as_any().downcast_ref::<Float32Array>().cloned())
                    .ok_or_else(|| bad(format!("column `{n}` is not f32 (schemas/tables.md)")))
            })
            .collect::<Result<_>>()?;
        for i in 0..batch.num_rows() {
            pos.push([0, 1, 2].map(|c| f32s[c].value(i) as f64));
            over.push(!f32s[3].is_null(i));
        }
    }
    Ok((pos, over))
}

/// The landmarks of every face in the landmarks table at `p` (a corpus's
/// `landmarks.parquet`) whose `origin` is `origin` (`file`, `detected` or
/// `registered`); empty when there is no such table.
pub fn landmarks_table(p: &Path, origin: &str) -> Result<BTreeMap<String, Landmarks>> {
    let mut out: BTreeMap<String, Landmarks> = BTreeMap::new();
    if !p.is_file() {
        return Ok(out);
    }
    let t = Columns::read(p, &["face", "landmark", "origin", "x", "y", "z"])?;
    let (f, l, o) = (t.text("face")?, t.text("landmark")?, t.text("origin")?);
    let (x, y, z) = (t.f64("x")?, t.f64("y")?, t.f64("z")?);
    for i in 0..t.len() {
        if o[i] != origin {
            continue;
        }
        let (Some(x), Some(y), Some(z)) = (x[i], y[i], z[i]) else {
            continue;
        };
        let name: LandmarkName = serde_json::from_value(serde_json::Value::String(l[i].clone()))
            .map_err(|_| {
                Error::invalid(
                    p.display().to_string(),
                    format!("unknown landmark `{}`", l[i]),
                )
            })?;
        out.entry(f[i].clone()).or_default().insert(name, [x, y, z]);
    }
    Ok(out)
}

/// The submitted mesh of `face`, in the corpus frame.
fn submitted_mesh(dir: &Path, face: &Face, frame: SubmissionFrame) -> Result<(Mesh, String)> {
    let Some((path, rel)) = MESH_EXTENSIONS.iter().find_map(|e| {
        let rel = format!("{}.{e}", face.id);
        let p = dir.join(&rel);
        p.is_file().then_some((p, rel))
    }) else {
        return Err(missing_file(dir, &face.id, "mesh"));
    };
    let mut m = crate::io::read_mesh(&path, None, &Default::default())?;
    if frame == SubmissionFrame::Input {
        for p in &mut m.positions {
            *p = face.frame.apply(*p);
        }
    }
    Ok((m, rel))
}

/// The submitted landmarks of `face`, in the corpus frame.
fn submitted_landmarks(
    dir: &Path,
    face: &Face,
    frame: SubmissionFrame,
) -> Result<(Landmarks, String)> {
    let rel = format!("{}.landmarks.json", face.id);
    let p = dir.join(&rel);
    if !p.is_file() {
        return Err(missing_file(dir, &face.id, "landmarks"));
    }
    let rows = match frame {
        SubmissionFrame::Corpus => FrameTransform::identity(),
        SubmissionFrame::Input => face.frame,
    };
    Ok((crate::pipeline::read_landmarks(&p, &rows)?, rel))
}

fn missing_file(dir: &Path, id: &str, what: &str) -> Error {
    let expected = if what == "mesh" {
        format!("{id}.off (or .obj, .ply, .stl)")
    } else {
        format!("{id}.landmarks.json")
    };
    Error::invalid(
        dir.display().to_string(),
        format!("the submission has no {what} for face {id}: expected {expected}; every scored face needs one (--split picks the faces)"),
    )
}

/// Refuses a mesh whose size is far from the face's: a submission in
/// metres or centimetres, or in the wrong frame's units.
fn check_units(
    sub: &[[f64; 3]],
    face: &[[f64; 3]],
    file: &str,
    frame: SubmissionFrame,
) -> Result<()> {
    let diag = |p: &[[f64; 3]]| {
        Mesh::new(p.to_vec(), Vec::new())
            .bounds()
            .map_or(0.0, |(lo, hi)| mesh::norm(mesh::sub(hi, lo)))
    };
    let (a, b) = (diag(sub), diag(face));
    let r = a / b;
    if !(r > 0.2 && r < 5.0) {
        let hint = if (r - 0.001).abs() < 0.0005 {
            " (it looks like metres)"
        } else if (r - 0.1).abs() < 0.05 {
            " (it looks like centimetres)"
        } else {
            ""
        };
        let want = match frame {
            SubmissionFrame::Corpus => "millimetres in the corpus frame",
            SubmissionFrame::Input => "the scan's own units (--frame input)",
        };
        return Err(Error::invalid(
            file.to_string(),
            format!("the mesh is {a:.3} across, the face {b:.1} mm{hint}: write it in {want}"),
        ));
    }
    Ok(())
}

/// Scores a submission.
pub fn score(req: &Request) -> Result<Score> {
    let target = locate(&req.target, req.split, req.sealed.as_deref())?;
    if !req.submission.is_dir() {
        return Err(Error::invalid(
            req.submission.display().to_string(),
            "the submission is not a folder: give the folder of per-face files",
        ));
    }
    if req.truth.is_some() && req.task != Task::Correspondence {
        return Err(Error::invalid(
            "score --truth",
            "scoring against truth meshes is for the correspondence task only",
        ));
    }
    let faces = faces(&target.corpus, req.split, target.train_only)?;
    let reference = crate::io::read_mesh(
        &target.corpus.join("reference.off"),
        None,
        &Default::default(),
    )?;
    let labels = read::regions(&target.corpus, reference.n_vertices())?;
    let truth_lm = match req.task {
        Task::Correspondence => BTreeMap::new(),
        _ => landmarks_table(&target.landmarks, "file")?,
    };
    let registered_lm = match req.task {
        Task::Reconstruction => landmarks_table(&target.landmarks, "registered")?,
        _ => BTreeMap::new(),
    };
    // Per face: its file, its distances, and per distance the region (or
    // the landmark) it belongs to.
    let per_face: Vec<(String, Vec<f64>, Vec<usize>)> = faces
        .par_iter()
        .map(|face| match req.task {
            Task::Correspondence => {
                correspondence(req, &target.shapes, face, &reference, labels.as_deref())
            }
            Task::Landmarks => landmarks(req, face, truth_lm.get(&face.id)),
            Task::Reconstruction => reconstruction(
                req,
                &target.shapes,
                face,
                labels.as_deref(),
                truth_lm.get(&face.id).or(registered_lm.get(&face.id)),
            ),
        })
        .collect::<Result<_>>()?;

    let pooled: Vec<f64> = per_face.iter().flat_map(|f| f.1.iter().copied()).collect();
    let overall = ErrorStats::of(&pooled).ok_or_else(|| {
        Error::invalid(
            req.submission.display().to_string(),
            "nothing could be scored: no face has a distance (for landmarks: no landmark shared with the ground truth)",
        )
    })?;
    let mut region_scores = Vec::new();
    if req.task != Task::Landmarks && labels.is_some() {
        for (k, name) in regions::REGIONS.iter().enumerate() {
            let d: Vec<f64> = per_face
                .iter()
                .flat_map(|f| f.1.iter().zip(&f.2).filter(|x| *x.1 == k).map(|x| *x.0))
                .collect();
            if let Some(errors) = ErrorStats::of(&d) {
                region_scores.push(RegionScore {
                    region: name.to_string(),
                    errors,
                });
            }
        }
    }
    let mut landmark_scores = Vec::new();
    if req.task == Task::Landmarks {
        for name in LandmarkName::ALL {
            let k = name as usize;
            let d: Vec<f64> = per_face
                .iter()
                .flat_map(|f| f.1.iter().zip(&f.2).filter(|x| *x.1 == k).map(|x| *x.0))
                .collect();
            let missing = faces
                .iter()
                .zip(&per_face)
                .filter(|(face, f)| {
                    truth_lm
                        .get(&face.id)
                        .is_some_and(|t| t.get(name).is_some())
                        && !f.2.contains(&k)
                })
                .count();
            if d.is_empty() && missing == 0 {
                continue;
            }
            let n = d.len();
            let mean = if n > 0 {
                d.iter().sum::<f64>() / n as f64
            } else {
                f64::NAN
            };
            let std = if n > 0 {
                (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt()
            } else {
                f64::NAN
            };
            landmark_scores.push(LandmarkScore {
                landmark: name.as_str().to_string(),
                n,
                missing,
                mean_mm: mean,
                std_mm: std,
                max_mm: d.iter().copied().fold(f64::NAN, f64::max),
                within_10mm: stats::share_within(&d, 10.0),
                within_20mm: stats::share_within(&d, 20.0),
            });
        }
    }
    let face_scores = faces
        .iter()
        .zip(&per_face)
        .filter_map(|(face, f)| {
            ErrorStats::of(&f.1).map(|errors| FaceScore {
                face: face.id.clone(),
                file: f.0.clone(),
                errors,
            })
        })
        .collect();
    Ok(Score {
        tool: "facecorpus".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        task: req.task,
        target: target.info,
        split: req.split,
        frame: req.frame,
        alignment: (req.task == Task::Reconstruction).then_some(req.alignment),
        against: if req.truth.is_some() {
            "truth"
        } else {
            "corpus"
        }
        .into(),
        overall,
        regions: region_scores,
        landmarks: landmark_scores,
        faces: face_scores,
    })
}

type FaceDistances = (String, Vec<f64>, Vec<usize>);

fn correspondence(
    req: &Request,
    shapes: &Path,
    face: &Face,
    reference: &Mesh,
    labels: Option<&[u8]>,
) -> Result<FaceDistances> {
    let (sub, file) = submitted_mesh(&req.submission, face, req.frame)?;
    let shown = req.submission.join(&file).display().to_string();
    if sub.n_vertices() != reference.n_vertices() {
        return Err(Error::invalid(
            shown,
            format!(
                "has {} vertices, the reference {}: a correspondence submission is in the reference's topology (same vertices, same order as reference.off)",
                sub.n_vertices(),
                reference.n_vertices()
            ),
        ));
    }
    let (mut pos, over) = shape(shapes, face.ok_index, &face.id)?;
    if pos.len() != sub.n_vertices() {
        return Err(Error::invalid(
            shapes.display().to_string(),
            format!(
                "face {} has {} vertices, reference.off {}; rebuild the corpus",
                face.id,
                pos.len(),
                sub.n_vertices()
            ),
        ));
    }
    if let Some(dir) = &req.truth {
        let (t, file) = submitted_mesh(dir, face, req.frame)?;
        let shown = dir.join(&file).display().to_string();
        if t.n_vertices() != pos.len() {
            return Err(Error::invalid(
                shown,
                format!(
                    "has {} vertices, the reference {}: the truth is in the reference's topology",
                    t.n_vertices(),
                    pos.len()
                ),
            ));
        }
        check_units(&t.positions, &pos, &shown, req.frame)?;
        pos = t.positions;
    }
    check_units(&sub.positions, &pos, &shown, req.frame)?;
    let (mut d, mut r) = (Vec::new(), Vec::new());
    for i in 0..pos.len() {
        if over[i] {
            d.push(mesh::norm(mesh::sub(sub.positions[i], pos[i])));
            r.push(labels.map_or(0, |l| l[i] as usize));
        }
    }
    Ok((file, d, r))
}

fn landmarks(req: &Request, face: &Face, truth: Option<&Landmarks>) -> Result<FaceDistances> {
    let (sub, file) = submitted_landmarks(&req.submission, face, req.frame)?;
    let (mut d, mut r) = (Vec::new(), Vec::new());
    if let Some(truth) = truth {
        for (name, t) in &truth.0 {
            if let Some(s) = sub.get(*name) {
                d.push(mesh::norm(mesh::sub(s, *t)));
                r.push(*name as usize);
            }
        }
    }
    Ok((file, d, r))
}

fn reconstruction(
    req: &Request,
    shapes: &Path,
    face: &Face,
    labels: Option<&[u8]>,
    truth: Option<&Landmarks>,
) -> Result<FaceDistances> {
    let (sub, file) = submitted_mesh(&req.submission, face, req.frame)?;
    let shown = req.submission.join(&file).display().to_string();
    let (lm, lm_file) = submitted_landmarks(&req.submission, face, req.frame)?;
    let empty = Landmarks::new();
    let truth = truth.unwrap_or(&empty);
    let shared = lm.shared_names(truth);
    if shared.len() < 3 {
        return Err(Error::invalid(
            req.submission.join(&lm_file).display().to_string(),
            format!(
                "shares {} landmarks with face {}'s ({}); the alignment needs at least 3",
                shared.len(),
                face.id,
                truth
                    .0
                    .keys()
                    .map(|n| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let src: Vec<[f64; 3]> = shared.iter().filter_map(|n| lm.get(*n)).collect();
    let dst: Vec<[f64; 3]> = shared.iter().filter_map(|n| truth.get(*n)).collect();
    let (pos, over) = shape(shapes, face.ok_index, &face.id)?;
    check_units(&sub.positions, &pos, &shown, req.frame)?;
    let t = align(&src, &dst, req.alignment).map_err(|e| {
        Error::invalid(
            req.submission.join(&lm_file).display().to_string(),
            e.to_string(),
        )
    })?;
    let aligned = Mesh::new(
        sub.positions
            .iter()
            .map(|p| crate::register::tps::apply_linear(&t, *p))
            .collect(),
        sub.triangles.clone(),
    );
    let index = crate::geometry::spatial::SurfaceIndex::new(&aligned).map_err(|e| {
        Error::invalid(
            shown.clone(),
            format!("{e}; a reconstruction needs triangles"),
        )
    })?;
    let other = (regions::REGIONS.len() - 1) as u8;
    let (mut d, mut r) = (Vec::new(), Vec::new());
    for i in 0..pos.len() {
        let region = labels.map_or(0, |l| l[i]);
        if over[i] && (labels.is_none() || region != other) {
            d.push(index.closest(pos[i]).t);
            r.push(region as usize);
        }
    }
    Ok((file, d, r))
}

/// The similarity (or rigid) map from `src` to `dst` by least squares.
fn align(src: &[[f64; 3]], dst: &[[f64; 3]], how: Alignment) -> Result<([[f64; 3]; 3], [f64; 3])> {
    let (m, c) = crate::register::tps::umeyama(src, dst, None)?;
    match how {
        Alignment::Similarity => Ok((m, c)),
        Alignment::Rigid => {
            let s = mesh::norm(m[0]);
            let r = m.map(|row| row.map(|x| x / s));
            let n = src.len() as f64;
            let mean = |p: &[[f64; 3]]| {
                mesh::scale(p.iter().fold([0.0; 3], |a, q| mesh::add(a, *q)), 1.0 / n)
            };
            let (ms, md) = (mean(src), mean(dst));
            let rm = [
                mesh::dot(r[0], ms),
                mesh::dot(r[1], ms),
                mesh::dot(r[2], ms),
            ];
            Ok((r, mesh::sub(md, rm)))
        }
    }
}

fn f(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".into()
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1} %", 100.0 * x)
    } else {
        "–".into()
    }
}

impl Score {
    /// The score as pretty JSON (ends with a newline).
    pub fn json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The score as a Markdown report: what was scored, then the tables.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let t = &self.target;
        s.push_str(&format!(
            "# Score: {} task on {} {} ({})\n\n",
            self.task.as_str(),
            t.name,
            t.version,
            t.kind
        ));
        if self.against == "truth" {
            s.push_str("- scored against the truth meshes given with --truth, not the corpus's registered faces\n");
        }
        s.push_str(&format!(
            "- target manifest blake3: `{}`\n- split: {}, {} faces scored\n- submission frame: {}\n",
            t.manifest_blake3,
            json_word(&self.split),
            self.faces.len(),
            json_word(&self.frame)
        ));
        if let Some(a) = self.alignment {
            s.push_str(&format!(
                "- alignment on the landmarks: {}\n",
                json_word(&a)
            ));
        }
        s.push_str(&format!("- scored by facecorpus {}\n\n", self.tool_version));
        let head = "| | n | mean (mm) | median | p95 | max | within 1 mm | 2 mm | 5 mm |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        let row = |name: &str, e: &ErrorStats| {
            format!(
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                e.n,
                f(e.mean_mm, 3),
                f(e.median_mm, 3),
                f(e.p95_mm, 3),
                f(e.max_mm, 3),
                pct(e.within_1mm),
                pct(e.within_2mm),
                pct(e.within_5mm)
            )
        };
        if self.task == Task::Landmarks {
            s.push_str("| landmark | n | missing | mean (mm) | std | max | within 10 mm | within 20 mm |\n|---|---:|---:|---:|---:|---:|---:|---:|\n");
            for l in &self.landmarks {
                s.push_str(&format!(
                    "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                    l.landmark,
                    l.n,
                    l.missing,
                    f(l.mean_mm, 2),
                    f(l.std_mm, 2),
                    f(l.max_mm, 2),
                    pct(l.within_10mm),
                    pct(l.within_20mm)
                ));
            }
            s.push_str(&format!("\nAll landmarks pooled:\n\n{head}"));
            s.push_str(&row("all", &self.overall));
        } else {
            s.push_str(head);
            s.push_str(&row("**all**", &self.overall));
            for r in &self.regions {
                s.push_str(&row(&r.region, &r.errors));
            }
        }
        s.push_str(&format!(
            "\n## Per face\n\n{}",
            head.replacen("| |", "| face |", 1)
        ));
        for fs in &self.faces {
            s.push_str(&row(&fs.face, &fs.errors));
        }
        s
    }
}

fn json_word<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_alignment_keeps_the_scale() {
        let src = [
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 10.0, 0.0],
            [0.0, 0.0, 10.0],
        ];
        let dst: Vec<[f64; 3]> = src
            .iter()
            .map(|p| [2.0 * p[1] + 5.0, -2.0 * p[0], 2.0 * p[2] + 1.0])
            .collect();
        let sim = align(&src, &dst, Alignment::Similarity).unwrap();
        for (p, q) in src.iter().zip(&dst) {
            let a = crate::register::tps::apply_linear(&sim, *p);
            assert!(mesh::norm(mesh::sub(a, *q)) < 1e-9);
        }
        let rigid = align(&src, &dst, Alignment::Rigid).unwrap();
        assert!((mesh::norm(rigid.0[0]) - 1.0).abs() < 1e-12);
        // The rigid map puts the centroids together.
        let c = |p: &[[f64; 3]]| p.iter().fold([0.0; 3], |a, q| mesh::add(a, *q));
        let moved: Vec<[f64; 3]> = src
            .iter()
            .map(|p| crate::register::tps::apply_linear(&rigid, *p))
            .collect();
        assert!(mesh::norm(mesh::sub(c(&moved), c(&dst))) < 1e-9);
    }

    #[test]
    fn error_stats_of_known_distances() {
        let e = ErrorStats::of(&[0.5, 1.5, 2.5, 6.0]).unwrap();
        assert_eq!(e.n, 4);
        assert!((e.mean_mm - 2.625).abs() < 1e-12);
        assert!((e.median_mm - 2.0).abs() < 1e-12);
        assert_eq!(
            (e.within_1mm, e.within_2mm, e.within_5mm),
            (0.25, 0.5, 0.75)
        );
        assert!(ErrorStats::of(&[]).is_none());
    }

    #[test]
    fn found_frames_parse() {
        let t = frame_of("+y/+z", 10.0).unwrap();
        assert_eq!(t.apply([0.0, 1.0, 0.0]), [0.0, 0.0, 10.0]);
        assert!(frame_of("+y", 1.0).is_err());
        assert!(frame_of("+y/+y", 1.0).is_err());
    }
}
