//! What the build records: the stage names and versions the cache keys and
//! the manifest carry, and the per-face records ([`FaceInput`], the stages'
//! cached artefacts, [`FaceRecord`]) that the orchestrator
//! ([`crate::pipeline`]) fills and the corpus writer ([`crate::corpus`])
//! publishes.

use crate::anatomy::{LandmarkName, Landmarks};
use crate::corpus::cache::StageKey;
use crate::error::{Error, RejectCode};
use crate::geometry::features::CompactFeatures;
use crate::geometry::spikes::DespikeReport;
use crate::landmarks::detect::FaceLandmarks;
use crate::landmarks::pose::FrameFound;
use crate::mesh::clean::CleanReport;
use crate::register::gates::GateMetrics;
use crate::register::icp::RayCounts;
use crate::stats::Stats;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Versions of the stages: bump one when its code changes its output.
pub mod versions {
    /// ingest (2: the prepared scan keeps the reader's warnings)
    pub const INGEST: u32 = 2;
    /// clean
    pub const CLEAN: u32 = 1;
    /// normalise (2: the prepared scan carries the frame found with
    /// `input.up = "auto"`)
    pub const NORMALISE: u32 = 2;
    /// smooth (2: runs after despike)
    pub const SMOOTH: u32 = 2;
    /// despike (2: before smoothing, and the local rule by default)
    pub const DESPIKE: u32 = 2;
    /// features
    pub const FEATURES: u32 = 2;
    /// landmarks (detection; 4: the frame check; 5: the pose search; 6:
    /// its scale fit and share rule; 7: the parts' verdict on the frame;
    /// 8: the thin-plate spline's sums in lanes, which move its values in
    /// their last bits)
    pub const LANDMARKS: u32 = 8;
    /// the face check's verdict (1: cached since the shards of issue 19)
    pub const FACE_CHECK: u32 = 1;
    /// register and measure (4: the summary carries the quality gates'
    /// metrics, and an empty sample's distance statistics are NaN, not 0;
    /// 5: the refit's normals from the spline's Jacobian, and the spline's
    /// sums in lanes)
    pub const REGISTER: u32 = 5;
}

/// The stages of a face, in order (`features` runs only when used,
/// `landmarks` only with `landmarks.source = "detect"`).
pub const STAGES: [&str; 13] = [
    "ingest",
    "clean",
    "normalise",
    "despike",
    "smooth",
    "face_check",
    "features",
    "landmarks",
    "tps",
    "refit",
    "prior",
    "icp",
    "measure",
];

/// The wall time of one stage of one face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTime {
    /// The stage, one of [`STAGES`].
    pub stage: String,
    /// Milliseconds.
    pub ms: f64,
}

/// A [`StageTime`] of `stage` and `ms`.
pub(crate) fn stage_time(stage: &str, ms: f64) -> StageTime {
    StageTime {
        stage: stage.into(),
        ms,
    }
}

/// The `features` artefact: the compact features and the stage's time.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FeatureArtefact {
    /// The features.
    pub features: CompactFeatures,
    /// ms of the stage.
    pub ms: f64,
}

/// One scan found in the input folder.
#[derive(Debug, Clone)]
pub struct FaceInput {
    /// The face id: the path relative to the folder, without extension, `/` as `__`.
    pub id: String,
    /// Relative path (with `/`).
    pub rel: String,
    /// Absolute path of the scan.
    pub path: PathBuf,
    /// Its landmark file.
    pub landmarks: PathBuf,
    /// Its dense ground truth, if the recipe names one and it exists.
    pub truth: Option<PathBuf>,
}

/// Statistics of one registration step.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepStats {
    /// "tps", "refit", "prior" or "icp".
    pub phase: String,
    /// ICP iteration (1-based) for "icp", else 0.
    pub iteration: u32,
    /// Distance from the registered vertices to the scan surface.
    pub surface: Stats,
    /// Correspondence error against dense ground truth, where available.
    pub truth: Option<Stats>,
    /// Ray counts (ICP steps only).
    pub rays: Option<RayCounts>,
}

/// Everything about a registered face except its vertex positions.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FaceSummary {
    /// Per-step statistics; the last is the final result.
    pub steps: Vec<StepStats>,
    /// The landmark names the spline used.
    pub landmarks_used: Vec<LandmarkName>,
    /// The scan's landmark file (canonical, mm; empty without one).
    pub scan_landmarks: Landmarks,
    /// What automatic detection found, when it ran.
    pub detected: Option<FaceLandmarks>,
    /// The reference landmarks carried by the registered face.
    pub registered_landmarks: Landmarks,
    /// Ray counts summed over the ICP iterations.
    pub rays: RayCounts,
    /// Accepted matches per refit round.
    pub refit_matches: Vec<u32>,
    /// Vertices and triangles after cleaning.
    pub clean_vertices: u32,
    /// Triangles after cleaning.
    pub clean_triangles: u32,
    /// Input counts.
    pub input_vertices: u32,
    /// Input triangles.
    pub input_triangles: u32,
    /// What cleaning removed.
    pub clean: CleanReport,
    /// mm per unit height.
    pub mm_per_unit: f64,
    /// What spike removal did.
    pub despike: Option<DespikeReport>,
    /// Wall time of tps, refit, icp and measure.
    pub ms: Vec<StageTime>,
    /// The quality gates' metrics ([`gates`](crate::register::gates)), judged against the recipe's
    /// `[gates]` each build.
    pub gates: GateMetrics,
}

/// The registered shape of a face (the `register` cache entry).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FaceShape {
    /// Registered positions (reference topology), canonical, mm.
    pub positions: Vec<[f64; 3]>,
    /// Per vertex, the final distance to the scan surface (mm); NaN for a
    /// vertex that does not lie over the scan (see [`measure`](crate::measure)).
    pub distance: Vec<f32>,
}

/// The result of registering and measuring one face.
#[derive(Debug, Clone)]
pub struct FaceResult {
    /// Summary (the `summary` cache entry).
    pub summary: FaceSummary,
    /// The shape (the `register` cache entry).
    pub shape: FaceShape,
}

/// Why a face was rejected: the stage's stable code and the message
/// (which names the file and, for a file's defect, the place in it).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Rejection {
    /// The stage the face stopped at.
    pub code: RejectCode,
    /// What went wrong.
    pub message: String,
}

impl Rejection {
    /// A rejection at stage `code` saying `message`.
    pub fn new(code: RejectCode, message: impl Into<String>) -> Rejection {
        Rejection {
            code,
            message: message.into(),
        }
    }

    /// The rejection for error `e`: its own stage when it was marked with
    /// one ([`Error::at_stage`]), else `code`.
    pub fn of(e: Error, code: RejectCode) -> Rejection {
        Rejection {
            code: e.stage().unwrap_or(code),
            message: e.to_string(),
        }
    }
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// The outcome of one face in this build.
#[derive(Debug, Clone)]
pub struct FaceRecord {
    /// The input.
    pub input: FaceInput,
    /// blake3 of the scan file.
    pub source_blake3: String,
    /// blake3 of the landmark file ("" when unreadable).
    pub landmarks_blake3: String,
    /// "train" or "test".
    pub split: &'static str,
    /// The result key and summary, or why the face was rejected.
    pub outcome: std::result::Result<(StageKey, FaceSummary), Rejection>,
    /// Stages computed in this build (empty = all reused).
    pub computed: Vec<&'static str>,
    /// The key of the face's `features` entry, when the stage ran.
    pub features_key: Option<StageKey>,
    /// What detection found (also for a face its sanity check rejected).
    pub detected: Option<FaceLandmarks>,
    /// The scan's landmark file (empty without one), the ground truth of
    /// detection.
    pub file_landmarks: Landmarks,
    /// Wall time of every stage of the face (when it was computed, in this
    /// build or an earlier one), in [`STAGES`] order.
    pub ms: Vec<StageTime>,
    /// What the reader dropped from the scan, and why (empty when it was
    /// read whole, or not read).
    pub read_warnings: Vec<String>,
    /// The frame the search found for the scan (`input.up = "auto"`).
    pub frame: Option<FrameFound>,
    /// The quality gates' metrics, when the face got as far as them (also
    /// for a face they rejected), and the gates it failed.
    pub gates: Option<(GateMetrics, Vec<String>)>,
    /// Bytes of the face's cache entries (those its keys name that exist).
    pub cache_bytes: u64,
}
