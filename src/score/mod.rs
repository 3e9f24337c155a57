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
//!
//! The parts: `answers` (locating the target and its sealed part, the
//! faces, shapes and landmark tables, reading and checking each face's
//! submitted files) and `report` (the JSON and the Markdown).

mod answers;
mod report;

pub use answers::landmarks_table;

use crate::anatomy::{LandmarkName, Landmarks};
use crate::corpus::regions;
use crate::error::{Error, Result};
use crate::mesh::{self, Mesh};
use crate::published::read;
use crate::stats;
use answers::{check_units, submitted_landmarks, submitted_mesh, Face};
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
pub use crate::geometry::tps::Alignment;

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

/// Scores a submission.
pub fn score(req: &Request) -> Result<Score> {
    let target = answers::locate(&req.target, req.split, req.sealed.as_deref())?;
    if !req.submission.is_dir() {
        return Err(Error::input(
            req.submission.display().to_string(),
            "the submission is not a folder: give the folder of per-face files",
        ));
    }
    if req.truth.is_some() && req.task != Task::Correspondence {
        return Err(Error::setting(
            "score --truth",
            "scoring against truth meshes is for the correspondence task only",
        ));
    }
    let faces = answers::faces(&target.corpus, req.split, target.train_only)?;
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
    let per_face: Vec<FaceDistances> = faces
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
        Error::input(
            req.submission.display().to_string(),
            "nothing could be scored: no face has a distance (for landmarks: no landmark shared with the ground truth)",
        )
    })?;
    let region_scores = if req.task != Task::Landmarks && labels.is_some() {
        region_scores(&per_face)
    } else {
        Vec::new()
    };
    let landmark_scores = if req.task == Task::Landmarks {
        landmark_scores(&faces, &per_face, &truth_lm)
    } else {
        Vec::new()
    };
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

/// The pooled errors per face region (the third element of each face's
/// distances names the region).
fn region_scores(per_face: &[FaceDistances]) -> Vec<RegionScore> {
    let mut region_scores = Vec::new();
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
    region_scores
}

/// The errors per landmark over the faces, and how many faces whose
/// ground truth has the landmark the submission misses it on.
fn landmark_scores(
    faces: &[Face],
    per_face: &[FaceDistances],
    truth_lm: &BTreeMap<String, Landmarks>,
) -> Vec<LandmarkScore> {
    let mut landmark_scores = Vec::new();
    for name in LandmarkName::ALL {
        let k = name as usize;
        let d: Vec<f64> = per_face
            .iter()
            .flat_map(|f| f.1.iter().zip(&f.2).filter(|x| *x.1 == k).map(|x| *x.0))
            .collect();
        let missing = faces
            .iter()
            .zip(per_face)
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
    landmark_scores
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
        return Err(Error::input(
            shown,
            format!(
                "has {} vertices, the reference {}: a correspondence submission is in the reference's topology (same vertices, same order as reference.off)",
                sub.n_vertices(),
                reference.n_vertices()
            ),
        ));
    }
    let (mut pos, over) = answers::shape(shapes, face.ok_index, &face.id)?;
    if pos.len() != sub.n_vertices() {
        return Err(Error::input(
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
            return Err(Error::input(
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
        return Err(Error::input(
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
    let (pos, over) = answers::shape(shapes, face.ok_index, &face.id)?;
    check_units(&sub.positions, &pos, &shown, req.frame)?;
    let t = align(&src, &dst, req.alignment).map_err(|e| {
        Error::input(
            req.submission.join(&lm_file).display().to_string(),
            e.to_string(),
        )
    })?;
    let aligned = Mesh::new(
        sub.positions
            .iter()
            .map(|p| crate::geometry::tps::apply_linear(&t, *p))
            .collect(),
        sub.triangles.clone(),
    );
    let index = crate::geometry::spatial::SurfaceIndex::new(&aligned).map_err(|e| {
        Error::input(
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
    crate::geometry::tps::align(src, dst, how)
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
            let a = crate::geometry::tps::apply_linear(&sim, *p);
            assert!(mesh::norm(mesh::sub(a, *q)) < 1e-9);
        }
        let rigid = align(&src, &dst, Alignment::Rigid).unwrap();
        assert!((mesh::norm(rigid.0[0]) - 1.0).abs() < 1e-12);
        // The rigid map puts the centroids together.
        let c = |p: &[[f64; 3]]| p.iter().fold([0.0; 3], |a, q| mesh::add(a, *q));
        let moved: Vec<[f64; 3]> = src
            .iter()
            .map(|p| crate::geometry::tps::apply_linear(&rigid, *p))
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
}
