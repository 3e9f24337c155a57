//! The stage graph: runs every face through its stages and reduces the corpus.
//!
//! Per face, in parallel (rayon), each stage keyed by content
//! ([`crate::corpus::cache`]):
//!
//! ```text
//! ingest -> clean -> normalise -> smooth -> despike -> [features] -> register (+ measure)
//! ```
//!
//! `ingest` reads the scan, its landmark file and its optional dense ground
//! truth and converts them to the canonical frame in mm; `clean` repairs the
//! mesh ([`crate::mesh::clean`]); `normalise` finds the unit-height scale
//! (thesis 3.2.2); `smooth` is Taubin smoothing; `despike` is the thesis's
//! spike removal (5.2.1, [`crate::geometry::spikes`]); `features` computes
//! the per-vertex features ([`crate::geometry::features`]) when something
//! uses them (the recipe's `features.export`); `register` is the TPS,
//! refit and normal-ray ICP ([`crate::register`]); `measure` computes the
//! distances of every step.
//!
//! Order: the thesis smooths first (3.2.2) and removes spikes "before
//! establishing the correspondence" (5.2.1) because the eye spikes trap
//! the landmark rules; so `despike` runs right after `smooth`, and the
//! features, the landmarks and the registration all see the spike-free
//! mesh.
//!
//! The artefacts of `smooth` and `despike` (the prepared scan), of
//! `features` (compact, [`CompactFeatures`]) and of `register`+`measure`
//! (the face result) are kept in the cache, each with the wall time of
//! the stages that made it; `measure` shares the register entry because
//! it needs every intermediate step, which is too large to keep. A face
//! that fails any stage is reported with the reason and the build carries
//! on. Then, in id order and one face at a time, the corpus is written
//! ([`crate::corpus`]).

use crate::corpus::cache::{Cache, StageKey};
use crate::error::{Error, Result};
use crate::frame::FrameTransform;
use crate::geometry::features::{self, CompactFeatures, FeatureParams};
use crate::geometry::spikes::{self, DespikeParams, DespikeReport};
use crate::geometry::{normalise, smooth, spatial::SurfaceIndex};
use crate::io::{self, landmarks as lmio};
use crate::landmarks::{Anchor, LandmarkName, Landmarks};
use crate::measure::{self, Stats};
use crate::mesh::clean::{self, CleanReport};
use crate::mesh::Mesh;
use crate::recipe::{InputMode, Plan};
use crate::register::icp::RayCounts;
use crate::register::{self, Reference};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Versions of the stages: bump one when its code changes its output.
pub mod versions {
    /// ingest
    pub const INGEST: u32 = 1;
    /// clean
    pub const CLEAN: u32 = 1;
    /// normalise
    pub const NORMALISE: u32 = 1;
    /// smooth
    pub const SMOOTH: u32 = 1;
    /// despike
    pub const DESPIKE: u32 = 1;
    /// features
    pub const FEATURES: u32 = 1;
    /// register and measure
    pub const REGISTER: u32 = 3;
}

/// The stages of a face, in order (`features` runs only when used).
pub const STAGES: [&str; 10] = [
    "ingest",
    "clean",
    "normalise",
    "smooth",
    "despike",
    "features",
    "tps",
    "refit",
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

fn stage_time(stage: &str, ms: f64) -> StageTime {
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

/// How the build runs.
#[derive(Debug, Clone, Default)]
pub struct BuildOptions {
    /// Worker threads (None: rayon's default).
    pub threads: Option<usize>,
    /// Any rejected scan makes the build fail.
    pub strict: bool,
    /// No progress output.
    pub quiet: bool,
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

/// A scan after ingest, clean, normalise and smooth (the `smooth`
/// artefact), and after spike removal (the `despike` artefact).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PreparedScan {
    /// The smoothed mesh, canonical frame, mm.
    pub mesh: Mesh,
    /// The landmarks, canonical frame, mm.
    pub landmarks: Landmarks,
    /// Dense ground truth (reference vertex count), canonical frame, mm.
    pub truth: Option<Vec<[f64; 3]>>,
    /// Vertices in the file.
    pub input_vertices: u32,
    /// Triangles in the file.
    pub input_triangles: u32,
    /// What cleaning removed.
    pub clean: CleanReport,
    /// mm per unit height (the face's height).
    pub mm_per_unit: f64,
    /// What spike removal did (None before the `despike` stage).
    pub despike: Option<DespikeReport>,
    /// Wall time of each stage so far.
    pub ms: Vec<StageTime>,
}

/// Statistics of one registration step.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepStats {
    /// "tps", "refit" or "icp".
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
    /// The scan's landmarks (canonical, mm).
    pub scan_landmarks: Landmarks,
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
}

/// The registered shape of a face (the `register` cache entry).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FaceShape {
    /// Registered positions (reference topology), canonical, mm.
    pub positions: Vec<[f64; 3]>,
    /// Per vertex, the final distance to the scan surface (mm); NaN for a
    /// vertex that does not lie over the scan (see [`measure`]).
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
    /// The result key and summary, or the rejection reason.
    pub outcome: std::result::Result<(StageKey, FaceSummary), String>,
    /// Stages computed in this build (empty = all reused).
    pub computed: Vec<&'static str>,
    /// The key of the face's `features` entry, when the stage ran.
    pub features_key: Option<StageKey>,
    /// Wall time of every stage of the face (when it was computed, in this
    /// build or an earlier one), in [`STAGES`] order.
    pub ms: Vec<StageTime>,
}

/// What a build did.
#[derive(Debug, Clone, Default)]
pub struct BuildSummary {
    /// Faces with at least one stage computed.
    pub computed: usize,
    /// Faces entirely reused from the cache.
    pub reused: usize,
    /// Rejected faces: id and reason.
    pub rejected: Vec<(String, String)>,
    /// Registered faces in the corpus.
    pub faces_ok: usize,
    /// Total ms computed per stage in this build.
    pub stage_ms: BTreeMap<String, f64>,
    /// Stage executions in this build.
    pub stage_runs: BTreeMap<String, usize>,
    /// Wall time of the whole build (s).
    pub seconds: f64,
}

/// Hex blake3 of a file, or an I/O error naming it.
pub fn hash_file(path: &Path) -> Result<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok((blake3::hash(&bytes).to_hex().to_string(), bytes))
}

/// The split of face `id` under `seed`: stable when faces are added.
pub fn split_of(id: &str, seed: u64, test_fraction: f64) -> &'static str {
    let mut h = blake3::Hasher::new();
    h.update(&seed.to_le_bytes());
    h.update(id.as_bytes());
    let b = h.finalize();
    let mut x = [0u8; 8];
    x.copy_from_slice(&b.as_bytes()[..8]);
    let u = (u64::from_le_bytes(x) >> 11) as f64 / (1u64 << 53) as f64;
    if u < test_fraction {
        "test"
    } else {
        "train"
    }
}

/// Lists the scans the plan's folder and glob select, sorted by path.
pub fn discover(plan: &Plan) -> Result<Vec<FaceInput>> {
    let glob = globset::Glob::new(&plan.glob)
        .map_err(|e| Error::invalid("input.glob", e.to_string()))?
        .compile_matcher();
    if !plan.folder.is_dir() {
        return Err(Error::invalid(
            plan.folder.display().to_string(),
            "the input folder does not exist; check input.folder in the recipe",
        ));
    }
    let mut out = Vec::new();
    for entry in walkdir::WalkDir::new(&plan.folder).sort_by_file_name() {
        let entry =
            entry.map_err(|e| Error::invalid(plan.folder.display().to_string(), e.to_string()))?;
        if !entry.file_type().is_file() {
            continue;
        }
        let path = entry.path().to_path_buf();
        let rel = path
            .strip_prefix(&plan.folder)
            .unwrap_or(&path)
            .to_string_lossy()
            .replace('\\', "/");
        if !glob.is_match(&rel) {
            continue;
        }
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let lm = dir.join(plan.landmarks.replace("{stem}", &stem));
        if lm == path {
            continue;
        }
        let truth = plan
            .truth
            .as_ref()
            .map(|t| dir.join(t.replace("{stem}", &stem)))
            .filter(|t| t.is_file());
        let id_rel = match rel.rfind('.') {
            Some(i) if !rel[i..].contains('/') => &rel[..i],
            _ => &rel[..],
        };
        out.push(FaceInput {
            id: id_rel.replace('/', "__"),
            rel,
            path,
            landmarks: lm,
            truth,
        });
    }
    Ok(out)
}

/// Reads a landmark file and converts it with the axes of `frame`, in the file's units.
pub fn read_landmarks(path: &Path, frame: &FrameTransform) -> Result<Landmarks> {
    let f = lmio::read(path)?;
    let t = FrameTransform {
        rows: frame.rows,
        mm_per_unit: f.units.mm(),
    };
    Ok(f.landmarks.map(|p| t.apply(p)))
}

/// Loads the plan's reference (canonical frame, mm) with its landmarks.
pub fn load_reference(plan: &Plan) -> Result<(Reference, StageKey)> {
    let (mh, _) = hash_file(&plan.reference_mesh)?;
    let (lh, _) = hash_file(&plan.reference_landmarks)?;
    let mut mesh = io::read_mesh(&plan.reference_mesh, None, &io::ReadOptions::default())?;
    for p in &mut mesh.positions {
        *p = plan.reference_frame.apply(*p);
    }
    let lms = read_landmarks(&plan.reference_landmarks, &plan.reference_frame)?;
    if lms.len() < 3 {
        return Err(Error::invalid(
            plan.reference_landmarks.display().to_string(),
            format!(
                "the reference has {} landmarks; registration needs at least 3",
                lms.len()
            ),
        ));
    }
    let key = StageKey::new(
        &[&StageKey(mh), &StageKey(lh)],
        "reference",
        1,
        &(
            plan.reference_frame.rows,
            plan.reference_frame.mm_per_unit,
            plan.register.refit.samples,
        ),
    );
    Ok((Reference::new(mesh, lms, plan.register.refit.samples), key))
}

struct Keys {
    smooth: StageKey,
    despike: StageKey,
    features: Option<StageKey>,
    register: StageKey,
}

/// The heat-kernel steps the later stages use (all of them when the
/// features are exported).
pub fn hks_steps_used(plan: &Plan) -> Vec<usize> {
    if plan.features.export {
        (0..plan.features.hks.steps).collect()
    } else {
        Vec::new()
    }
}

/// Whether the build runs the `features` stage.
pub fn features_used(plan: &Plan) -> bool {
    plan.features.export
}

fn stage_keys(
    plan: &Plan,
    src: &StageKey,
    lm: &StageKey,
    truth: &StageKey,
    reference: &StageKey,
) -> Keys {
    let fr = (plan.frame.rows, plan.frame.mm_per_unit);
    let ingest = StageKey::new(
        &[src, lm, truth],
        "ingest",
        versions::INGEST,
        &(plan.format, format!("{:?}", plan.read), fr),
    );
    let clean = StageKey::new(&[&ingest], "clean", versions::CLEAN, &plan.clean);
    let norm = StageKey::new(&[&clean], "normalise", versions::NORMALISE, &());
    let smooth = StageKey::new(&[&norm], "smooth", versions::SMOOTH, &plan.smooth);
    let despike = StageKey::new(&[&smooth], "despike", versions::DESPIKE, &plan.despike);
    let features = features_used(plan).then(|| {
        StageKey::new(
            &[&despike],
            "features",
            versions::FEATURES,
            &(plan.features.params(), hks_steps_used(plan)),
        )
    });
    let register = StageKey::new(
        &[&despike, reference],
        "register",
        versions::REGISTER,
        &plan.register,
    );
    Keys {
        smooth,
        despike,
        features,
        register,
    }
}

/// Ingest, clean, normalise and smooth one scan whose file bytes were
/// already read (to hash them).
pub fn prepare(
    plan: &Plan,
    face: &FaceInput,
    scan_bytes: &[u8],
    lm_bytes_ok: bool,
    n_reference: usize,
) -> Result<PreparedScan> {
    let t = Instant::now();
    let raw = io::parse_mesh(scan_bytes, &face.path, plan.format, &plan.read)?;
    let landmarks = if lm_bytes_ok {
        read_landmarks(&face.landmarks, &plan.frame)?
    } else {
        return Err(Error::invalid(
            face.landmarks.display().to_string(),
            "the scan's landmark file is missing (set input.landmarks in the recipe)",
        ));
    };
    let truth = match &face.truth {
        Some(p) => {
            let m = io::read_mesh(p, None, &io::ReadOptions::default())?;
            if m.n_vertices() != n_reference {
                return Err(Error::invalid(
                    p.display().to_string(),
                    format!(
                        "ground truth has {} vertices; the reference has {n_reference}",
                        m.n_vertices()
                    ),
                ));
            }
            Some(m.positions.iter().map(|q| plan.frame.apply(*q)).collect())
        }
        None => None,
    };
    let mut mesh = raw;
    for p in &mut mesh.positions {
        *p = plan.frame.apply(*p);
    }
    let ms_ingest = t.elapsed().as_secs_f64() * 1e3;
    let mut p = prepare_mesh(mesh, landmarks, &plan.clean, &plan.smooth, &face.path)?;
    p.truth = truth;
    p.ms[0].ms = ms_ingest;
    Ok(p)
}

/// Cleans, normalises and smooths a scan already in the canonical frame
/// (the `clean`, `normalise` and `smooth` stages); `path` names the scan in
/// errors. The ingest time is left at 0 for the caller to fill in.
pub fn prepare_mesh(
    mesh: Mesh,
    landmarks: Landmarks,
    clean_params: &crate::recipe::CleanParams,
    smooth_params: &smooth::TaubinParams,
    path: &Path,
) -> Result<PreparedScan> {
    let t = Instant::now();
    let input_vertices = mesh.n_vertices() as u32;
    let input_triangles = mesh.n_triangles() as u32;
    let cleaned = clean::clean(&mesh, clean_params.components);
    if cleaned.mesh.n_triangles() == 0 {
        return Err(Error::invalid(
            path.display().to_string(),
            "no triangles are left after cleaning (the file holds no usable surface)",
        ));
    }
    let ms_clean = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let mm_per_unit = normalise::unit_height_scale(&cleaned.mesh).ok_or_else(|| {
        Error::invalid(
            path.display().to_string(),
            "the scan is flat along the up axis; check the up axis (input.up, --up)",
        )
    })?;
    let ms_norm = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let mut mesh = cleaned.mesh;
    smooth::taubin(&mut mesh, smooth_params);
    let ms_smooth = t.elapsed().as_secs_f64() * 1e3;
    Ok(PreparedScan {
        mesh,
        landmarks,
        truth: None,
        input_vertices,
        input_triangles,
        clean: cleaned.report,
        mm_per_unit,
        despike: None,
        ms: vec![
            stage_time("ingest", 0.0),
            stage_time("clean", ms_clean),
            stage_time("normalise", ms_norm),
            stage_time("smooth", ms_smooth),
        ],
    })
}

/// The `despike` stage: the thesis's spike removal on a prepared scan.
pub fn despike_stage(mut scan: PreparedScan, params: &DespikeParams) -> PreparedScan {
    let t = Instant::now();
    let report = spikes::despike(&mut scan.mesh, params);
    scan.despike = Some(report);
    scan.ms
        .push(stage_time("despike", t.elapsed().as_secs_f64() * 1e3));
    scan
}

/// The `features` stage: every per-vertex feature of the spike-free scan,
/// compacted to the heat-kernel steps in `keep`. Errors name `path`.
pub fn features_stage(
    scan: &PreparedScan,
    params: &FeatureParams,
    keep: &[usize],
    path: &Path,
) -> Result<FeatureArtefact> {
    let t = Instant::now();
    let f = features::compute_features(&scan.mesh, params)
        .map_err(|e| Error::invalid(path.display().to_string(), format!("features: {e}")))?;
    let features = CompactFeatures::new(&f, keep);
    Ok(FeatureArtefact {
        features,
        ms: t.elapsed().as_secs_f64() * 1e3,
    })
}

/// Registers the reference onto a prepared scan and measures every step.
/// Errors name `path` (the scan).
pub fn register_and_measure(
    params: &register::RegisterParams,
    reference: &Reference,
    anchors: &[Anchor],
    scan: &PreparedScan,
    path: &Path,
) -> Result<FaceResult> {
    let index = SurfaceIndex::new(&scan.mesh)
        .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
    let reg = register::register(reference, &index, &scan.landmarks, params)
        .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
    let t = Instant::now();
    let covered = scan
        .truth
        .as_ref()
        .map(|t| measure::covered(t, &index, 2.0));
    let mut steps = Vec::new();
    let has_refit = !reg.refit_matches.is_empty();
    for (k, snap) in reg.snapshots.iter().enumerate() {
        let (phase, iteration, rays) = match (k, has_refit) {
            (0, _) => ("tps", 0, None),
            (1, true) => ("refit", 0, None),
            (k, true) => ("icp", (k - 1) as u32, Some(reg.rays[k - 2])),
            (k, false) => ("icp", k as u32, Some(reg.rays[k - 1])),
        };
        let surface = Stats::of(&measure::surface_distances(snap, &index));
        let truth = match (&scan.truth, &covered) {
            (Some(t), Some(c)) => Some(Stats::of(&measure::correspondence_errors(snap, t, c))),
            _ => None,
        };
        steps.push(StepStats {
            phase: phase.into(),
            iteration,
            surface,
            truth,
            rays,
        });
    }
    let positions = reg.positions().to_vec();
    let distance = measure::vertex_distances(&positions, &index)
        .into_iter()
        .map(|d| d.map_or(f32::NAN, |d| d as f32))
        .collect();
    let mut registered_landmarks = Landmarks::new();
    for a in anchors {
        registered_landmarks.insert(a.name, a.position(&positions));
    }
    let mut rays = RayCounts::default();
    for r in &reg.rays {
        rays.add(r);
    }
    let ms_measure = t.elapsed().as_secs_f64() * 1e3;
    Ok(FaceResult {
        summary: FaceSummary {
            steps,
            landmarks_used: reg.landmarks_used,
            scan_landmarks: scan.landmarks.clone(),
            registered_landmarks,
            rays,
            refit_matches: reg.refit_matches,
            clean_vertices: scan.mesh.n_vertices() as u32,
            clean_triangles: scan.mesh.n_triangles() as u32,
            input_vertices: scan.input_vertices,
            input_triangles: scan.input_triangles,
            clean: scan.clean,
            mm_per_unit: scan.mm_per_unit,
            despike: scan.despike.clone(),
            ms: vec![
                stage_time("tps", reg.ms[0]),
                stage_time("refit", reg.ms[1]),
                stage_time("icp", reg.ms[2]),
                stage_time("measure", ms_measure),
            ],
        },
        shape: FaceShape {
            positions,
            distance,
        },
    })
}

fn synth_stamp(plan: &Plan) -> String {
    format!(
        "{}\n{}\n",
        env!("CARGO_PKG_VERSION"),
        serde_json::to_string(&plan.synth).unwrap_or_default()
    )
}

/// Generates the synthetic input of a `mode = "synth"` recipe unless it is already there.
pub fn ensure_synth(plan: &Plan) -> Result<bool> {
    let stamp_path = plan.folder.join("synth.stamp");
    let stamp = synth_stamp(plan);
    if std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str()) {
        return Ok(false);
    }
    let opts = crate::synth::SynthOptions {
        faces: plan.synth.faces,
        scan_vertices: plan.synth.scan_vertices,
        reference_vertices: plan.synth.reference_vertices,
        seed: plan.synth.seed,
        ..Default::default()
    };
    crate::synth::write_dataset(&plan.folder, &opts)?;
    io::write_atomic(&stamp_path, stamp.as_bytes())?;
    Ok(true)
}

/// Generates the input of a `mode = "sfm"` recipe unless it is already there.
pub fn ensure_sfm(plan: &Plan) -> Result<bool> {
    let stamp_path = plan.folder.join("sfm.stamp");
    let stamp = format!(
        "{}\n{}\n",
        env!("CARGO_PKG_VERSION"),
        serde_json::to_string(&plan.sfm).unwrap_or_default()
    );
    if std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str()) {
        return Ok(false);
    }
    let model = crate::synth::sfm::SurreyModel::load(&plan.sfm.model)?;
    crate::synth::sfm::write_dataset(&model, &plan.folder, &plan.sfm)?;
    io::write_atomic(&stamp_path, stamp.as_bytes())?;
    Ok(true)
}

/// The progress display: a bar over the faces and, under it, one line per
/// worker thread with the face and stage it is working on. Hidden when
/// `--quiet` or when stderr is not a terminal (plain lines are printed then).
struct Progress {
    faces: ProgressBar,
    workers: Vec<ProgressBar>,
}

impl Progress {
    fn new(n: usize, quiet: bool) -> Progress {
        let shown = !quiet && std::io::stderr().is_terminal();
        let multi = MultiProgress::with_draw_target(if shown {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        let faces = multi.add(ProgressBar::new(n as u64));
        faces.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} faces  {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let style = ProgressStyle::with_template("  {prefix:>10} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner());
        let workers = (0..rayon::current_num_threads())
            .map(|k| {
                let w = multi.add(ProgressBar::new_spinner());
                w.set_style(style.clone());
                w.set_prefix(format!("worker {k}"));
                w
            })
            .collect();
        Progress { faces, workers }
    }

    /// Reports that the current worker runs `stage` on `face`.
    fn stage(&self, face: &str, stage: &str) {
        if let Some(w) = rayon::current_thread_index().and_then(|k| self.workers.get(k)) {
            w.set_message(format!("{face}: {stage}"));
        }
    }

    fn finish(&self) {
        for w in &self.workers {
            w.finish_and_clear();
        }
        self.faces.finish_and_clear();
    }
}

/// Processes one face through every stage, using the cache.
fn run_face(
    plan: &Plan,
    cache: &Cache,
    reference: &Reference,
    reference_key: &StageKey,
    anchors: &[Anchor],
    face: &FaceInput,
    progress: &Progress,
) -> FaceRecord {
    let mut computed = Vec::new();
    let mut ms = Vec::new();
    progress.stage(&face.id, "hashing inputs");
    let split = split_of(&face.id, plan.split.seed, plan.split.test_fraction);
    let mut features_key = None;
    let (src_hash, lm_hash, outcome) = (|| {
        let (src_hash, scan_bytes) = match hash_file(&face.path) {
            Ok(x) => x,
            Err(e) => return (String::new(), String::new(), Err(e.to_string())),
        };
        let (lm_hash, lm_ok) = match hash_file(&face.landmarks) {
            Ok((h, _)) => (h, true),
            Err(_) => (String::new(), false),
        };
        let truth_hash = face
            .truth
            .as_ref()
            .and_then(|t| hash_file(t).ok())
            .map(|x| x.0)
            .unwrap_or_default();
        let keys = stage_keys(
            plan,
            &StageKey(src_hash.clone()),
            &StageKey(lm_hash.clone()),
            &StageKey(truth_hash),
            reference_key,
        );
        let fail = |e: Error| Err(e.to_string());
        // The despiked scan: from the cache, or from the smoothed one.
        let mut despiked: Option<PreparedScan> = None;
        let mut get_despiked = |computed: &mut Vec<&'static str>| -> Result<PreparedScan> {
            if let Some(p) = &despiked {
                return Ok(p.clone());
            }
            let p = match cache.get::<PreparedScan>("despike", &keys.despike) {
                Some(p) => p,
                None => {
                    let smoothed = match cache.get::<PreparedScan>("smooth", &keys.smooth) {
                        Some(p) => p,
                        None => {
                            progress.stage(&face.id, "ingest, clean, normalise, smooth");
                            let p = prepare(
                                plan,
                                face,
                                &scan_bytes,
                                lm_ok,
                                reference.mesh.n_vertices(),
                            )?;
                            computed.extend(["ingest", "clean", "normalise", "smooth"]);
                            cache.put("smooth", &keys.smooth, &p)?;
                            p
                        }
                    };
                    progress.stage(&face.id, "despike");
                    let p = despike_stage(smoothed, &plan.despike);
                    computed.push("despike");
                    cache.put("despike", &keys.despike, &p)?;
                    p
                }
            };
            despiked = Some(p.clone());
            Ok(p)
        };
        // Stage times of the prepared scan, read once (small) for the timings.
        let scan_ms = match cache.get::<PreparedScan>("despike", &keys.despike) {
            Some(p) => p.ms,
            None => match get_despiked(&mut computed) {
                Ok(p) => p.ms,
                Err(e) => return (src_hash, lm_hash, fail(e)),
            },
        };
        ms.extend(scan_ms);
        if let Some(fk) = &keys.features {
            let art = match cache.get::<FeatureArtefact>("features", fk) {
                Some(a) => a,
                None => {
                    let scan = match get_despiked(&mut computed) {
                        Ok(p) => p,
                        Err(e) => return (src_hash, lm_hash, fail(e)),
                    };
                    progress.stage(&face.id, "features");
                    let a = match features_stage(
                        &scan,
                        &plan.features.params(),
                        &hks_steps_used(plan),
                        &face.path,
                    ) {
                        Ok(a) => a,
                        Err(e) => return (src_hash, lm_hash, fail(e)),
                    };
                    computed.push("features");
                    if let Err(e) = cache.put("features", fk, &a) {
                        return (src_hash, lm_hash, fail(e));
                    }
                    a
                }
            };
            ms.push(stage_time("features", art.ms));
            features_key = Some(fk.clone());
        }
        if let Some(r) = cache.get::<FaceSummary>("summary", &keys.register) {
            if cache.contains("register", &keys.register) {
                ms.extend(r.ms.iter().cloned());
                return (src_hash, lm_hash, Ok((keys.register, r)));
            }
        }
        let prepared = match get_despiked(&mut computed) {
            Ok(p) => p,
            Err(e) => return (src_hash, lm_hash, fail(e)),
        };
        progress.stage(&face.id, "register, measure");
        let result =
            match register_and_measure(&plan.register, reference, anchors, &prepared, &face.path) {
                Ok(r) => r,
                Err(e) => return (src_hash, lm_hash, fail(e)),
            };
        computed.extend(["tps", "refit", "icp", "measure"]);
        let stored = cache
            .put("register", &keys.register, &result.shape)
            .and_then(|_| cache.put("summary", &keys.register, &result.summary));
        if let Err(e) = stored {
            return (src_hash, lm_hash, fail(e));
        }
        ms.extend(result.summary.ms.iter().cloned());
        (src_hash, lm_hash, Ok((keys.register, result.summary)))
    })();
    FaceRecord {
        input: face.clone(),
        source_blake3: src_hash,
        landmarks_blake3: lm_hash,
        split,
        outcome,
        computed,
        features_key,
        ms,
    }
}

/// Builds (or updates) the corpus that `plan` describes.
pub fn build(plan: &Plan, opts: &BuildOptions) -> Result<BuildSummary> {
    let start = Instant::now();
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = opts.threads {
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| Error::invalid("threads", e.to_string()))?;
    pool.install(|| build_in_pool(plan, opts, start))
}

fn build_in_pool(plan: &Plan, opts: &BuildOptions, start: Instant) -> Result<BuildSummary> {
    let say = |s: String| {
        if !opts.quiet {
            eprintln!("{s}");
        }
    };
    if plan.mode == InputMode::Synth && ensure_synth(plan)? {
        say(format!(
            "generated {} synthetic scans in {}",
            plan.synth.faces,
            plan.folder.display()
        ));
    }
    if plan.mode == InputMode::Sfm && ensure_sfm(plan)? {
        say(format!(
            "re-scanned {} Surrey Face Model faces into {}",
            plan.sfm.faces,
            plan.folder.display()
        ));
    }
    let faces = discover(plan)?;
    if faces.is_empty() {
        return Err(Error::invalid(
            plan.folder.display().to_string(),
            format!("no file matches input.glob = \"{}\"", plan.glob),
        ));
    }
    let (reference, reference_key) = load_reference(plan)?;
    let anchors = crate::landmarks::anchor(&reference.landmarks, &reference.mesh)?;
    let cache = Cache::new(&plan.output);
    say(format!(
        "building {} {} from {} scans in {} ({} threads)",
        plan.name,
        plan.version,
        faces.len(),
        plan.folder.display(),
        rayon::current_num_threads()
    ));
    let pb = Progress::new(faces.len(), opts.quiet);
    let plain = !opts.quiet && !std::io::stderr().is_terminal();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let records: Vec<FaceRecord> = faces
        .par_iter()
        .map(|f| {
            let r = run_face(plan, &cache, &reference, &reference_key, &anchors, f, &pb);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            let what = match (&r.outcome, r.computed.is_empty()) {
                (Err(_), _) => "rejected",
                (Ok(_), true) => "reused",
                (Ok(_), false) => "computed",
            };
            if plain {
                eprintln!("[{k}/{}] {} {what}", faces.len(), f.id);
            }
            pb.faces.set_message(format!("{} {what}", f.id));
            pb.faces.inc(1);
            pb.stage("", "idle");
            r
        })
        .collect();
    pb.finish();

    let mut summary = BuildSummary::default();
    for r in &records {
        match &r.outcome {
            Ok(_) => {
                summary.faces_ok += 1;
                if r.computed.is_empty() {
                    summary.reused += 1;
                } else {
                    summary.computed += 1;
                }
                for st in &r.computed {
                    let t = r.ms.iter().find(|t| t.stage == *st).map_or(0.0, |t| t.ms);
                    *summary.stage_ms.entry(st.to_string()).or_insert(0.0) += t;
                    *summary.stage_runs.entry(st.to_string()).or_insert(0) += 1;
                }
            }
            Err(e) => {
                summary.computed += 1;
                summary.rejected.push((r.input.id.clone(), e.clone()));
            }
        }
    }
    say("writing the corpus".into());
    crate::corpus::write_corpus(plan, &cache, &reference, &records)?;
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
