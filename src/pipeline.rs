//! The stage graph: runs every face through its stages and reduces the corpus.
//!
//! Per face, in parallel (rayon), each stage keyed by content
//! ([`crate::corpus::cache`]):
//!
//! ```text
//! ingest -> clean -> normalise -> despike -> smooth -> [features] -> register (+ measure)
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
//! establishing the correspondence" (5.2.1), because the eye spikes trap
//! the landmark rules. Here `despike` runs *before* `smooth`: Taubin
//! smoothing spreads a one-vertex spike over its rings into a low bump
//! that no spike test can tell from the face (on tuning scans, 1,413
//! vertices stayed more than 1 mm off the true surface with the thesis's
//! order and rule, 755 with this order and the local rule, against 690
//! on the same scans without spikes; `docs/spikes.md`). The features,
//! the landmarks and the registration all see the despiked, smoothed
//! mesh.
//!
//! The artefacts of `despike` and `smooth` (the prepared scan), of
//! `features` (compact, [`CompactFeatures`]) and of `register`+`measure`
//! (the face result) are kept in the cache, each with the wall time of
//! the stages that made it; `measure` shares the register entry because
//! it needs every intermediate step, which is too large to keep. A face
//! that fails any stage is reported with the reason and the build carries
//! on. Then, in id order and one face at a time, the corpus is written
//! ([`crate::corpus`]).

use crate::corpus::cache::{Cache, StageKey};
use crate::corpus::record::{
    stage_time, versions, FaceInput, FaceRecord, FaceResult, FaceShape, FaceSummary,
    FeatureArtefact, StageTime, StepStats,
};
use crate::error::{Error, Result};
use crate::frame::FrameTransform;
use crate::geometry::features::{self, CompactFeatures, FeatureParams};
use crate::geometry::spikes::{self, DespikeParams, DespikeReport};
use crate::geometry::{normalise, smooth, spatial::SurfaceIndex};
use crate::io::{self, landmarks as lmio};
use crate::landmarks::detect::{self, FaceLandmarks};
use crate::landmarks::pose::{self, FrameFound};
use crate::landmarks::trained::{ControlSource, TrainReport, TrainedModel, TrainingFace};
use crate::landmarks::{Anchor, LandmarkName, Landmarks};
use crate::measure;
use crate::mesh::clean::{self, CleanReport};
use crate::mesh::Mesh;
use crate::recipe::{InputMode, Plan, DEFAULT_GLOB};
use crate::register::gates::{self, GateMetrics, GateParams};
use crate::register::icp::RayCounts;
use crate::register::{self, Reference};
use crate::stats::Stats;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How the build runs.
#[derive(Debug, Clone, Default)]
pub struct BuildOptions {
    /// Worker threads (None: rayon's default).
    pub threads: Option<usize>,
    /// Any rejected scan makes the build fail.
    pub strict: bool,
    /// No progress output.
    pub quiet: bool,
    /// Compute only this shard's faces into the cache, and write no
    /// corpus ([`build_shard`]).
    pub shard: Option<Shard>,
    /// This build merges `N` shards: report, per shard, the faces it had
    /// to compute ([`BuildSummary::missing`]).
    pub merge: Option<u32>,
    /// Called after every face, whatever `quiet` says (the Python
    /// package's progress bar).
    pub progress: Option<ProgressHook>,
}

/// A function the build calls after every face it finishes, from the
/// worker thread that finished it: the phase (`train`: the training
/// faces' features, before a model is trained; `faces`: the build's
/// faces), the faces done in that phase and the faces in it.
#[derive(Clone)]
pub struct ProgressHook(pub std::sync::Arc<ProgressFn>);

/// The function a [`ProgressHook`] holds: `(phase, done, total)`.
pub type ProgressFn = dyn Fn(&str, u64, u64) + Send + Sync;

impl std::fmt::Debug for ProgressHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressHook")
    }
}

/// A scan after ingest, clean, normalise and spike removal (the `despike`
/// artefact), and after smoothing (the `smooth` artefact).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PreparedScan {
    /// The mesh (despiked, then smoothed, as far as the stages ran),
    /// canonical frame, mm.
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
    /// What the reader dropped from the file, and why (see [`io::ReadReport`]).
    pub read_warnings: Vec<String>,
    /// The frame the search found (`input.up = "auto"`, [`orient_stage`]);
    /// None for a declared frame.
    pub frame: Option<FrameFound>,
}

/// What a build did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BuildSummary {
    /// Faces with at least one stage computed.
    pub computed: usize,
    /// Faces entirely reused from the cache.
    pub reused: usize,
    /// Rejected faces: id and reason.
    pub rejected: Vec<(String, String)>,
    /// Faces whose scan was read with warnings (data dropped): id and warnings.
    pub read_warnings: Vec<(String, Vec<String>)>,
    /// With `input.up = "auto"`: the ids of the scans the frame search
    /// found in each frame (`up/front`, e.g. `+y/+z`), in face order.
    pub frames: BTreeMap<String, Vec<String>>,
    /// Registered faces in the corpus.
    pub faces_ok: usize,
    /// Total ms computed per stage in this build.
    pub stage_ms: BTreeMap<String, f64>,
    /// Stage executions in this build.
    pub stage_runs: BTreeMap<String, usize>,
    /// Wall time of the whole build (s).
    pub seconds: f64,
    /// Things the user should know that did not stop the build (damaged
    /// cache entries that were recomputed, ...).
    pub warnings: Vec<String>,
    /// One line on the shape model (built, or why not); none when the
    /// recipe turns it off.
    pub model: Option<String>,
    /// The shard this build computed (no corpus written), if it was one.
    pub shard: Option<Shard>,
    /// Bytes of the cache entries of the build's faces.
    pub cache_bytes: u64,
    /// With [`BuildOptions::merge`]: the faces the merge had to compute
    /// (not in the cache), by the shard that should have computed them.
    pub missing: Vec<(u32, Vec<String>)>,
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
///
/// Never taken as scans: the reference mesh and its landmarks, and every
/// file that is the landmark or truth file of a scan (by `input.landmarks`
/// and `input.truth`). With the default glob ([`DEFAULT_GLOB`]) only files
/// with a scan extension (`.txt`, `.bjut`, `.off` and its variants
/// `.coff`, `.noff`, `.cnoff`, `.stoff`, `.obj`, `.ply`, `.stl`, any
/// case) are scans, and a file `<stem>.<tag>.<ext>` beside a scan `<stem>.<ext>` is
/// that scan's companion (the generator's `<stem>.truth.off`), not a scan.
/// Symbolic links are followed; a match that is a folder or a broken link
/// is listed, so that the build rejects it by name instead of dropping it.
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
    let default = plan.glob == DEFAULT_GLOB;
    let mut found = Vec::new();
    for entry in walkdir::WalkDir::new(&plan.folder).sort_by_file_name() {
        let entry =
            entry.map_err(|e| Error::invalid(plan.folder.display().to_string(), e.to_string()))?;
        if entry.depth() == 0 {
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
        // A folder is listed (to be rejected by name) only when its name
        // has a scan extension.
        let scan_ext = io::Format::from_path(&path).is_some();
        if (entry.file_type().is_dir() || default) && !scan_ext {
            continue;
        }
        found.push((path, rel));
    }
    let same = |a: &Path, b: &Path| {
        a == b
            || matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y)
    };
    let stem_of = |p: &Path| {
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let companions = |p: &Path| {
        let stem = stem_of(p);
        let dir = p.parent().unwrap_or(Path::new(".")).to_path_buf();
        let lm = dir.join(plan.landmarks.replace("{stem}", &stem));
        let truth = plan
            .truth
            .as_ref()
            .map(|t| dir.join(t.replace("{stem}", &stem)));
        (dir, stem, lm, truth)
    };
    // Landmark and truth files of the candidates, and the bare stems of
    // candidates (`face_000` of `face_000.txt`) per folder.
    let mut taken: std::collections::BTreeSet<PathBuf> = std::collections::BTreeSet::new();
    let mut stems: std::collections::BTreeSet<(PathBuf, String)> = Default::default();
    for (p, _) in &found {
        let (dir, stem, lm, truth) = companions(p);
        taken.insert(lm);
        taken.extend(truth);
        if !stem.contains('.') {
            stems.insert((dir, stem));
        }
    }
    let mut out = Vec::new();
    for (path, rel) in found {
        if taken.contains(&path)
            || same(&path, &plan.reference_mesh)
            || same(&path, &plan.reference_landmarks)
        {
            continue;
        }
        let (dir, stem, lm, truth) = companions(&path);
        if lm == path {
            continue;
        }
        if default {
            if let Some((base, _)) = stem.split_once('.') {
                if stems.contains(&(dir.clone(), base.to_string())) {
                    continue;
                }
            }
        }
        let truth = truth.filter(|t| t.is_file());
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
    let t = frame.in_units(f.units);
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
    let reference = Reference::new(mesh, lms, plan.register.refit.samples).map_err(|e| {
        Error::invalid(
            format!(
                "{} (landmarks {})",
                plan.reference_mesh.display(),
                plan.reference_landmarks.display()
            ),
            e.to_string(),
        )
    })?;
    let reference = match &plan.register_prior {
        None => reference,
        Some(m) => {
            let file = crate::shape_model::file::read(&m.path)?;
            let prior = register::prior::ModelPrior::new(
                file,
                &reference.mesh,
                &reference.landmarks,
                plan.register.prior.components,
            )
            .map_err(|e| Error::invalid("register.prior.model", e.to_string()))?;
            reference.with_prior(prior)
        }
    };
    Ok((reference, key))
}

struct Keys {
    smooth: StageKey,
    despike: StageKey,
    face_check: Option<StageKey>,
    features: Option<StageKey>,
    landmarks: Option<StageKey>,
    register: StageKey,
}

impl Keys {
    /// Every cache entry of the face: (stage folder, key).
    fn entries(&self) -> Vec<(&'static str, StageKey)> {
        let mut v = vec![
            ("despike", self.despike.clone()),
            ("smooth", self.smooth.clone()),
        ];
        v.extend(self.face_check.clone().map(|k| ("face_check", k)));
        v.extend(self.features.clone().map(|k| ("features", k)));
        v.extend(self.landmarks.clone().map(|k| ("landmarks", k)));
        v.push(("register", self.register.clone()));
        v.push(("summary", self.register.clone()));
        v
    }
}

/// The heat-kernel steps the later stages use: all of them when the
/// features are exported, else those detection reads (the expert rules',
/// the recipe's `[train]` and the loaded model's).
pub fn hks_steps_used(plan: &Plan, model: Option<&TrainedModel>) -> Vec<usize> {
    let steps = if plan.features.hks.eigenpairs == 0 {
        0
    } else {
        plan.features.hks.steps
    };
    if plan.features.export {
        return (0..steps).collect();
    }
    if !plan.detects() {
        return Vec::new();
    }
    let mut s = detect::hks_steps_used(&plan.expert, model, steps);
    if plan.trained {
        s.extend(plan.train.hks_steps.iter().copied().filter(|&k| k < steps));
    }
    s.sort_unstable();
    s.dedup();
    s
}

/// Whether the build runs the `features` stage.
pub fn features_used(plan: &Plan) -> bool {
    plan.features.export || plan.detects()
}

fn stage_keys(
    plan: &Plan,
    src: &StageKey,
    lm: &StageKey,
    truth: &StageKey,
    reference: &StageKey,
    model: &ModelInfo,
) -> Keys {
    let fr = (plan.frame.rows, plan.frame.mm_per_unit);
    let ingest = StageKey::new(
        &[src, lm, truth],
        "ingest",
        versions::INGEST,
        &(plan.format, format!("{:?}", plan.read), fr),
    );
    let clean = StageKey::new(&[&ingest], "clean", versions::CLEAN, &plan.clean);
    let norm = StageKey::new(
        &[&clean],
        "normalise",
        versions::NORMALISE,
        &plan.frame_auto,
    );
    let despike = StageKey::new(&[&norm], "despike", versions::DESPIKE, &plan.despike);
    let smooth = StageKey::new(&[&despike], "smooth", versions::SMOOTH, &plan.smooth);
    let face_check = plan.face_check.enabled.then(|| {
        StageKey::new(
            &[&smooth],
            "face_check",
            versions::FACE_CHECK,
            &plan.face_check,
        )
    });
    let features = features_used(plan).then(|| {
        StageKey::new(
            &[&smooth],
            "features",
            versions::FEATURES,
            &(plan.features.params(), &model.hks_steps),
        )
    });
    let landmarks = match (&features, plan.detects()) {
        (Some(f), true) => Some(StageKey::new(
            &[f, reference, &model.key],
            "landmarks",
            versions::LANDMARKS,
            &(&plan.expert, plan.max_residual_mm),
        )),
        _ => None,
    };
    let mut up: Vec<&StageKey> = vec![&smooth, reference];
    if let Some(l) = &landmarks {
        up.push(l);
    }
    // A guided registration's key holds its model's hashes; without one
    // the key is what it always was.
    let prior = plan.register_prior.as_ref().map(|m| &m.blake3);
    let register = match (landmarks.is_some(), prior) {
        (true, None) => StageKey::new(
            &up,
            "register",
            versions::REGISTER,
            &(&plan.register, &plan.registration_landmarks),
        ),
        (false, None) => StageKey::new(&up, "register", versions::REGISTER, &plan.register),
        (true, Some(h)) => StageKey::new(
            &up,
            "register",
            versions::REGISTER,
            &(&plan.register, &plan.registration_landmarks, h),
        ),
        (false, Some(h)) => {
            StageKey::new(&up, "register", versions::REGISTER, &(&plan.register, h))
        }
    };
    Keys {
        smooth,
        despike,
        face_check,
        features,
        landmarks,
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
    let (raw, report) =
        io::parse_mesh_with_report(scan_bytes, &face.path, plan.format, &plan.read)?;
    let landmarks = if lm_bytes_ok {
        read_landmarks(&face.landmarks, &plan.frame)?
    } else if plan.detects() {
        Landmarks::new()
    } else {
        return Err(Error::invalid(
            face.landmarks.display().to_string(),
            "the scan's landmark file is missing (set input.landmarks in the recipe, or landmarks.source = \"detect\")",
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
    let mut p = prepare_mesh(mesh, landmarks, &plan.clean, &face.path)?;
    p.truth = truth;
    p.ms[0].ms = ms_ingest;
    p.read_warnings = report.warnings;
    if plan.frame_auto {
        p = orient_stage(p, &face.path)?;
    }
    Ok(p)
}

/// Cleans and normalises a scan already in the canonical frame (the
/// `clean` and `normalise` stages; [`despike_stage`] and
/// [`smooth_stage`] follow); `path` names the scan in errors. The ingest
/// time is left at 0 for the caller to fill in.
pub fn prepare_mesh(
    mesh: Mesh,
    landmarks: Landmarks,
    clean_params: &crate::mesh::clean::CleanParams,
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
    Ok(PreparedScan {
        mesh: cleaned.mesh,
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
        ],
        read_warnings: Vec::new(),
        frame: None,
    })
}

/// The frame search of `input.up = "auto"`, the first part of the
/// `normalise` stage: on a cleaned scan read in its own axes (mm), the
/// average face is fitted from every side ([`pose::estimate_frame`]) and
/// the scan, its landmarks and its ground truth are turned into the frame
/// of the signed axes nearest the fitted face's up and front, as if the
/// recipe had declared them; mm per unit height is measured again. Its
/// time is added to the stage's. `path` names the scan in errors.
pub fn orient_stage(mut scan: PreparedScan, path: &Path) -> Result<PreparedScan> {
    let t = Instant::now();
    let normals = scan.mesh.vertex_normals();
    let found = pose::estimate_frame(&scan.mesh, &normals).ok_or_else(|| {
        Error::invalid(
            path.display().to_string(),
            format!(
                "the frame search (input.up = \"auto\") needs at least 100 vertices, not {}; give input.up and input.front (--up, --front)",
                scan.mesh.n_vertices()
            ),
        )
    })?;
    let turn = FrameTransform::new(found.up, found.front, 1.0)
        .map_err(|m| Error::invalid(path.display().to_string(), m))?;
    for p in &mut scan.mesh.positions {
        *p = turn.apply(*p);
    }
    for p in scan.landmarks.0.values_mut() {
        *p = turn.apply(*p);
    }
    if let Some(truth) = &mut scan.truth {
        for p in truth.iter_mut() {
            *p = turn.apply(*p);
        }
    }
    scan.mm_per_unit = normalise::unit_height_scale(&scan.mesh).ok_or_else(|| {
        Error::invalid(
            path.display().to_string(),
            "the scan is flat along the up axis the frame search found; give input.up and input.front (--up, --front)",
        )
    })?;
    scan.frame = Some(found);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    if let Some(st) = scan.ms.iter_mut().find(|s| s.stage == "normalise") {
        st.ms += ms;
    }
    Ok(scan)
}

/// The `despike` stage: spike removal (thesis 5.2.1) on a cleaned and
/// normalised scan, before smoothing.
pub fn despike_stage(mut scan: PreparedScan, params: &DespikeParams) -> PreparedScan {
    let t = Instant::now();
    let report = spikes::despike(&mut scan.mesh, params);
    scan.despike = Some(report);
    scan.ms
        .push(stage_time("despike", t.elapsed().as_secs_f64() * 1e3));
    scan
}

/// The `smooth` stage: Taubin smoothing (thesis 3.2.2) of a despiked scan.
pub fn smooth_stage(mut scan: PreparedScan, params: &smooth::TaubinParams) -> PreparedScan {
    let t = Instant::now();
    smooth::taubin(&mut scan.mesh, params);
    scan.ms
        .push(stage_time("smooth", t.elapsed().as_secs_f64() * 1e3));
    scan
}

/// The face check (see [`crate::landmarks::face_check`]) on a prepared
/// scan: an error naming `path` and every failed test when the mesh does
/// not look like a face in its declared frame; nothing when it does, or
/// when `params` turns the check off.
pub fn face_check_stage(
    scan: &PreparedScan,
    params: &crate::landmarks::face_check::FaceCheckParams,
    path: &Path,
) -> Result<()> {
    if !params.enabled {
        return Ok(());
    }
    match face_check_verdict(scan, params).reason {
        None => Ok(()),
        Some(why) => Err(Error::invalid(path.display().to_string(), why)),
    }
}

/// The face check's verdict on one prepared scan, as the cache keeps it
/// (the reason holds no path: the scan's file may move).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaceCheckVerdict {
    /// Why the mesh is not taken for a face; none when it passed.
    pub reason: Option<String>,
    /// Wall time of the check (ms).
    pub ms: f64,
}

/// Runs the face check (whatever `params.enabled` says) and gives its
/// verdict.
pub fn face_check_verdict(
    scan: &PreparedScan,
    params: &crate::landmarks::face_check::FaceCheckParams,
) -> FaceCheckVerdict {
    let t = Instant::now();
    let c = crate::landmarks::face_check::check_face_with(&scan.mesh, params.parts);
    let reason = if c.passed() {
        None
    } else if let Some(f) = &scan.frame {
        Some(format!(
            "not a face (face check, in the frame up {}, front {} the frame search found for input.up = \"auto\"): {}; if it is a face, give its axes (input.up/input.front, --up/--front) and check the units, or turn the check off (face_check.enabled = false, --no-face-check)",
            f.up,
            f.front,
            c.problems.join("; ")
        ))
    } else {
        Some(c.reason())
    };
    FaceCheckVerdict {
        reason,
        ms: t.elapsed().as_secs_f64() * 1e3,
    }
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

/// What [`register_and_measure`] gives.
#[derive(Debug, Clone)]
pub enum Measured {
    /// The registered face, its gates measured (judge them with
    /// [`gates::check`]).
    Face(Box<FaceResult>),
    /// The landmarks failed their gates ([`gates::check`]'s messages):
    /// nothing was registered.
    Refused(GateMetrics, Vec<String>),
}

/// The reason of a face the gates reject (the scan's path, then every
/// failed gate).
pub fn gate_reason(path: &Path, failures: &[String]) -> String {
    format!(
        "{}: rejected by the quality gates: {}",
        path.display(),
        failures.join("; ")
    )
}

/// Registers the reference onto a prepared scan and measures every step,
/// after checking the landmark configuration against `gate_params` (a
/// configuration that fails is refused before the spline; the gates of
/// the registered face are measured, for the caller to judge). Errors
/// name `path` (the scan).
#[allow(clippy::too_many_arguments)]
pub fn register_and_measure(
    params: &register::RegisterParams,
    gate_params: &GateParams,
    reference: &Reference,
    anchors: &[Anchor],
    scan: &PreparedScan,
    detected: Option<&FaceLandmarks>,
    use_only: Option<&[LandmarkName]>,
    path: &Path,
) -> Result<Measured> {
    let landmarks = detected.map_or(&scan.landmarks, |d| &d.landmarks);
    // Detected landmarks: those the recipe lets the registration use, less
    // the shape check's outliers.
    let landmarks = &match detected {
        Some(d) => Landmarks(
            landmarks
                .0
                .iter()
                .filter(|(n, _)| use_only.is_none_or(|u| u.contains(n)))
                .filter(|(n, _)| !d.outliers.iter().any(|(o, _)| o == *n))
                .map(|(n, p)| (*n, *p))
                .collect(),
        ),
        None => landmarks.clone(),
    };
    let index = SurfaceIndex::new(&scan.mesh)
        .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
    let names = reference.landmarks.shared_names(landmarks);
    let landmark_gates = {
        let src: Vec<[f64; 3]> = names
            .iter()
            .filter_map(|n| reference.landmarks.get(*n))
            .collect();
        let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| landmarks.get(*n)).collect();
        gates::landmark_gates(&src, &dst, &index)
    };
    // Too few shared landmarks is the registration's own (clearer) error.
    if names.len() >= 3 {
        let m = GateMetrics {
            landmarks: landmark_gates,
            shape: None,
        };
        let failures = gates::check(&m, gate_params);
        if !failures.is_empty() {
            return Ok(Measured::Refused(m, failures));
        }
    }
    let reg = register::register(reference, &index, landmarks, params)
        .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
    let t = Instant::now();
    let covered = scan
        .truth
        .as_ref()
        .map(|t| measure::covered(t, &index, 2.0));
    let mut steps = Vec::new();
    let phases = reg.phases();
    // The last snapshot is the registered face: its distances are the
    // final ones too, computed once.
    let mut final_distance = Vec::new();
    for (k, snap) in reg.snapshots.iter().enumerate() {
        let (phase, iteration) = phases[k];
        let rays = (iteration > 0).then(|| reg.rays[iteration as usize - 1]);
        let d = measure::vertex_distances(snap, &index);
        let surface = Stats::of(&d.iter().flatten().copied().collect::<Vec<f64>>());
        if k + 1 == reg.snapshots.len() {
            final_distance = d;
        }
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
    let shape_gates = gates::shape_gates(&gates::ShapeInput {
        reference: &reference.mesh.positions,
        triangles: &reference.mesh.triangles,
        registered: &positions,
        distance: &final_distance,
        ray_hits: reg.rays.iter().map(|r| u64::from(r.ray_hits)).sum(),
        icp_iterations: reg.rays.len() as u32,
    });
    let distance = final_distance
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
    Ok(Measured::Face(Box::new(FaceResult {
        summary: FaceSummary {
            steps,
            landmarks_used: reg.landmarks_used,
            scan_landmarks: scan.landmarks.clone(),
            detected: detected.cloned(),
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
            ms: [
                Some(stage_time("tps", reg.ms[0])),
                Some(stage_time("refit", reg.ms[1])),
                reg.prior.is_some().then(|| stage_time("prior", reg.ms[2])),
                Some(stage_time("icp", reg.ms[3])),
                Some(stage_time("measure", ms_measure)),
            ]
            .into_iter()
            .flatten()
            .collect(),
            gates: GateMetrics {
                landmarks: landmark_gates,
                shape: Some(shape_gates),
            },
        },
        shape: FaceShape {
            positions,
            distance,
        },
    })))
}

/// Runs `generate` unless `<folder>/<name>.stamp` records this tool
/// version and these `settings`; then writes the stamp. True when it ran.
fn generate_once(
    plan: &Plan,
    name: &str,
    settings: &impl Serialize,
    generate: impl FnOnce() -> Result<()>,
) -> Result<bool> {
    if stamp_current(plan, name, settings) {
        return Ok(false);
    }
    generate()?;
    io::write_atomic(&stamp_path(plan, name), stamp_text(settings).as_bytes())?;
    Ok(true)
}

fn stamp_path(plan: &Plan, name: &str) -> PathBuf {
    plan.folder.join(format!("{name}.stamp"))
}

fn stamp_text(settings: &impl Serialize) -> String {
    format!(
        "{}\n{}\n",
        env!("CARGO_PKG_VERSION"),
        serde_json::to_string(settings).unwrap_or_default()
    )
}

/// True when `<folder>/<name>.stamp` records this tool version and these
/// `settings`: the generated input is there.
fn stamp_current(plan: &Plan, name: &str, settings: &impl Serialize) -> bool {
    std::fs::read_to_string(stamp_path(plan, name)).ok() == Some(stamp_text(settings))
}

/// Generates the synthetic input of a `mode = "synth"` recipe unless it is already there.
pub fn ensure_synth(plan: &Plan) -> Result<bool> {
    generate_once(plan, "synth", &plan.synth, || {
        let opts = crate::synth::SynthOptions {
            faces: plan.synth.faces,
            scan_vertices: plan.synth.scan_vertices,
            reference_vertices: plan.synth.reference_vertices,
            seed: plan.synth.seed,
            ..Default::default()
        };
        crate::synth::write_dataset(&plan.folder, &opts).map(|_| ())
    })
}

/// Generates the input of a `mode = "sfm"` recipe unless it is already there.
pub fn ensure_sfm(plan: &Plan) -> Result<bool> {
    generate_once(plan, "sfm", &plan.sfm, || {
        let model = crate::synth::sfm::SurreyModel::load(&plan.sfm.model)?;
        crate::synth::sfm::write_dataset(&model, &plan.folder, &plan.sfm).map(|_| ())
    })
}

/// Generates the faces of a `mode = "stress"` recipe unless they are already there.
pub fn ensure_stress(plan: &Plan) -> Result<bool> {
    generate_once(plan, "stress", &plan.stress, || {
        crate::synth::stress::write_dataset(&plan.folder, &plan.stress).map(|_| ())
    })
}

/// Generates the input of a `synth`, `sfm` or `stress` recipe when needed;
/// returns what it did, for the log.
pub fn ensure_input(plan: &Plan) -> Result<Option<String>> {
    Ok(match plan.mode {
        InputMode::Synth if ensure_synth(plan)? => Some(format!(
            "generated {} synthetic scans in {}",
            plan.synth.faces,
            plan.folder.display()
        )),
        InputMode::Sfm if ensure_sfm(plan)? => Some(format!(
            "re-scanned {} Surrey Face Model faces into {}",
            plan.sfm.faces,
            plan.folder.display()
        )),
        InputMode::Stress if ensure_stress(plan)? => Some(format!(
            "generated {} stress faces ({} variations) in {}",
            plan.stress.faces * plan.stress.variations().len(),
            plan.stress.variations().len(),
            plan.folder.display()
        )),
        _ => None,
    })
}

/// The progress display: a bar over the faces and, under it, one line per
/// worker thread with the face and stage it is working on. Hidden when
/// `--quiet` or when stderr is not a terminal (plain lines are printed then).
struct Progress {
    faces: ProgressBar,
    workers: Vec<ProgressBar>,
    /// The caller's hook, its phase, and the faces done.
    hook: Option<(ProgressHook, &'static str, std::sync::atomic::AtomicU64)>,
    total: u64,
}

impl Progress {
    fn new(n: usize, opts: &BuildOptions, phase: &'static str) -> Progress {
        let quiet = opts.quiet;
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
        Progress {
            faces,
            workers,
            hook: opts
                .progress
                .clone()
                .map(|h| (h, phase, std::sync::atomic::AtomicU64::new(0))),
            total: n as u64,
        }
    }

    /// Counts one face done, on the bar and to the hook.
    fn face_done(&self) {
        self.faces.inc(1);
        if let Some((hook, phase, done)) = &self.hook {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            (hook.0)(phase, k, self.total);
        }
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

/// The trained model a build detects with, and what its features keep.
#[derive(Debug, Clone)]
pub struct ModelInfo {
    /// The model (None: no detection, or expert rules only).
    pub model: Option<TrainedModel>,
    /// blake3 of the model file ("" without one).
    pub key: StageKey,
    /// The heat-kernel steps the features stage keeps.
    pub hks_steps: Vec<usize>,
}

impl ModelInfo {
    /// No model: file landmarks, or expert rules only.
    pub fn none(plan: &Plan) -> ModelInfo {
        ModelInfo {
            model: None,
            key: StageKey(String::new()),
            hks_steps: hks_steps_used(plan, None),
        }
    }

    /// The model in `path`.
    pub fn load(plan: &Plan, path: &Path) -> Result<ModelInfo> {
        let (hash, bytes) = hash_file(path)?;
        let model = TrainedModel::from_bytes(&bytes, path)?;
        let hks_steps = hks_steps_used(plan, Some(&model));
        Ok(ModelInfo {
            model: Some(model),
            key: StageKey(hash),
            hks_steps,
        })
    }
}

/// What every face of a build shares.
struct Ctx<'a> {
    plan: &'a Plan,
    cache: &'a Cache,
    reference: &'a Reference,
    reference_key: &'a StageKey,
    anchors: &'a [Anchor],
    model: &'a ModelInfo,
    progress: &'a Progress,
}

/// The front of a face: the despiked scan and, when used, its features,
/// from the cache or computed (and cached).
struct Front {
    keys: Keys,
    scan: PreparedScan,
    /// The face check's wall time, when it ran (in this build or an earlier one).
    face_check_ms: Option<f64>,
    features: Option<FeatureArtefact>,
}

fn front(
    ctx: &Ctx,
    face: &FaceInput,
    hashes: (&str, &str, &str),
    scan_bytes: &[u8],
    lm_ok: bool,
    computed: &mut Vec<&'static str>,
) -> Result<Front> {
    let (plan, cache) = (ctx.plan, ctx.cache);
    let keys = stage_keys(
        plan,
        &StageKey(hashes.0.into()),
        &StageKey(hashes.1.into()),
        &StageKey(hashes.2.into()),
        ctx.reference_key,
        ctx.model,
    );
    let scan = match cache.get::<PreparedScan>("smooth", &keys.smooth) {
        Some(p) => p,
        None => {
            let despiked = match cache.get::<PreparedScan>("despike", &keys.despike) {
                Some(p) => p,
                None => {
                    ctx.progress
                        .stage(&face.id, "ingest, clean, normalise, despike");
                    let n_ref = ctx.reference.mesh.n_vertices();
                    // A scan that fails here was read (and refused) in
                    // this build: it counts as computed.
                    let p = prepare(plan, face, scan_bytes, lm_ok, n_ref).inspect_err(|_| {
                        computed.push("ingest");
                    })?;
                    let p = despike_stage(p, &plan.despike);
                    computed.extend(["ingest", "clean", "normalise", "despike"]);
                    cache.put("despike", &keys.despike, &p)?;
                    p
                }
            };
            ctx.progress.stage(&face.id, "smooth");
            let p = smooth_stage(despiked, &plan.smooth);
            computed.push("smooth");
            cache.put("smooth", &keys.smooth, &p)?;
            p
        }
    };
    let verdict = match &keys.face_check {
        Some(k) => Some(match cache.get::<FaceCheckVerdict>("face_check", k) {
            Some(v) => v,
            None => {
                ctx.progress.stage(&face.id, "face check");
                let v = face_check_verdict(&scan, &plan.face_check);
                computed.push("face_check");
                cache.put("face_check", k, &v)?;
                v
            }
        }),
        None => None,
    };
    if let Some(why) = verdict.as_ref().and_then(|v| v.reason.clone()) {
        return Err(Error::invalid(face.path.display().to_string(), why));
    }
    let features = match &keys.features {
        Some(fk) => Some(match cache.get::<FeatureArtefact>("features", fk) {
            Some(a) => a,
            None => {
                ctx.progress.stage(&face.id, "features");
                computed.push("features");
                let a = features_stage(
                    &scan,
                    &plan.features.params(),
                    &ctx.model.hks_steps,
                    &face.path,
                )?;
                cache.put("features", fk, &a)?;
                a
            }
        }),
        None => None,
    };
    Ok(Front {
        keys,
        scan,
        face_check_ms: verdict.map(|v| v.ms),
        features,
    })
}

/// The inputs' hashes and bytes: (scan hash, scan bytes, landmark hash,
/// landmark file readable, truth hash).
fn hash_inputs(face: &FaceInput) -> Result<(String, Vec<u8>, String, bool, String)> {
    if face.path.is_dir() {
        return Err(Error::invalid(
            face.path.display().to_string(),
            "not a file but a folder whose name matches input.glob: rename it, or narrow input.glob",
        ));
    }
    let (src_hash, scan_bytes) = hash_file(&face.path)?;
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
    Ok((src_hash, scan_bytes, lm_hash, lm_ok, truth_hash))
}

/// Processes one face through every stage, using the cache.
fn run_face(ctx: &Ctx, face: &FaceInput) -> FaceRecord {
    let (plan, cache) = (ctx.plan, ctx.cache);
    let mut rec = FaceRecord {
        input: face.clone(),
        source_blake3: String::new(),
        landmarks_blake3: String::new(),
        split: split_of(&face.id, plan.split.seed, plan.split.test_fraction),
        outcome: Err(String::new()),
        computed: Vec::new(),
        features_key: None,
        detected: None,
        file_landmarks: Landmarks::new(),
        ms: Vec::new(),
        read_warnings: Vec::new(),
        frame: None,
        gates: None,
        cache_bytes: 0,
    };
    let mut entries: Vec<(&'static str, StageKey)> = Vec::new();
    ctx.progress.stage(&face.id, "hashing inputs");
    let outcome = (|| -> std::result::Result<(StageKey, FaceSummary), String> {
        let (src_hash, scan_bytes, lm_hash, lm_ok, truth_hash) =
            hash_inputs(face).map_err(|e| {
                rec.computed.push("ingest");
                e.to_string()
            })?;
        rec.source_blake3 = src_hash.clone();
        rec.landmarks_blake3 = lm_hash.clone();
        let fr = front(
            ctx,
            face,
            (&src_hash, &lm_hash, &truth_hash),
            &scan_bytes,
            lm_ok,
            &mut rec.computed,
        )
        .map_err(|e| e.to_string())?;
        entries = fr.keys.entries();
        rec.ms.extend(fr.scan.ms.iter().cloned());
        rec.ms
            .extend(fr.face_check_ms.map(|ms| stage_time("face_check", ms)));
        rec.file_landmarks = fr.scan.landmarks.clone();
        rec.read_warnings = fr.scan.read_warnings.clone();
        rec.frame = fr.scan.frame;
        if let (Some(fk), Some(a)) = (&fr.keys.features, &fr.features) {
            rec.ms.push(stage_time("features", a.ms));
            rec.features_key = Some(fk.clone());
        }
        if let (Some(lk), Some(a)) = (&fr.keys.landmarks, &fr.features) {
            let found = match cache.get::<FaceLandmarks>("landmarks", lk) {
                Some(f) => f,
                None => {
                    ctx.progress.stage(&face.id, "landmarks");
                    rec.computed.push("landmarks");
                    let feats = a.features.expand();
                    let model = ctx
                        .model
                        .model
                        .as_ref()
                        .map(|m| (m, &ctx.reference.landmarks));
                    let f = detect::detect_face(
                        &fr.scan.mesh,
                        &feats,
                        fr.scan.mm_per_unit,
                        &plan.expert,
                        model,
                        Some((&ctx.reference.landmarks, plan.max_residual_mm)),
                    )
                    .map_err(|e| format!("{}: landmarks: {e}", face.path.display()))?;
                    cache.put("landmarks", lk, &f).map_err(|e| e.to_string())?;
                    f
                }
            };
            rec.ms
                .push(stage_time("landmarks", found.ms_expert + found.ms_trained));
            rec.detected = Some(found);
        }
        if let Some(d) = &rec.detected {
            if !d.problems.is_empty() {
                return Err(format!(
                    "{}: the detected landmarks fail the sanity check: {}",
                    face.path.display(),
                    d.problems.join("; ")
                ));
            }
        }
        let keys = &fr.keys;
        // The gates are judged on every build (their thresholds are not
        // part of the cache key): a face the recipe's gates reject is
        // never published, cached or not.
        let judge = |summary: FaceSummary, seen: &mut Option<(GateMetrics, Vec<String>)>| {
            let failures = gates::check(&summary.gates, &plan.gates);
            *seen = Some((summary.gates, failures.clone()));
            if failures.is_empty() {
                Ok((keys.register.clone(), summary))
            } else {
                Err(gate_reason(&face.path, &failures))
            }
        };
        if let Some(r) = cache.get::<FaceSummary>("summary", &keys.register) {
            if cache.contains("register", &keys.register) {
                rec.ms.extend(r.ms.iter().cloned());
                return judge(r, &mut rec.gates);
            }
        }
        ctx.progress.stage(&face.id, "register, measure");
        rec.computed.push("tps");
        let measured = register_and_measure(
            &plan.register,
            &plan.gates,
            ctx.reference,
            ctx.anchors,
            &fr.scan,
            rec.detected.as_ref(),
            rec.detected
                .as_ref()
                .map(|_| plan.registration_landmarks.as_slice()),
            &face.path,
        )
        .map_err(|e| e.to_string())?;
        let result = match measured {
            Measured::Face(r) => r,
            Measured::Refused(m, failures) => {
                rec.gates = Some((m, failures.clone()));
                return Err(gate_reason(&face.path, &failures));
            }
        };
        rec.computed.extend(["refit", "icp", "measure"]);
        if ctx.reference.prior.is_some() {
            rec.computed.push("prior");
        }
        cache
            .put("register", &keys.register, &result.shape)
            .and_then(|_| cache.put("summary", &keys.register, &result.summary))
            .map_err(|e| e.to_string())?;
        rec.ms.extend(result.summary.ms.iter().cloned());
        judge(result.summary, &mut rec.gates)
    })();
    rec.outcome = outcome;
    rec.cache_bytes = entries.iter().map(|(st, k)| cache.size(st, k)).sum();
    rec
}

/// What training did.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Where the model was written.
    pub model_path: PathBuf,
    /// blake3 of the model file.
    pub model_blake3: String,
    /// The training report.
    pub report: TrainReport,
    /// The report as Markdown (written beside the model).
    pub markdown: String,
    /// Training faces skipped (no landmark file, or a failed stage), with the reason.
    pub skipped: Vec<(String, String)>,
    /// Seconds spent in training proper (features excluded).
    pub seconds: f64,
}

impl TrainOutcome {
    /// One line for the log.
    pub fn summary(&self) -> String {
        format!(
            "trained the landmark model on {} faces in {:.1} s ({} skipped): {} (blake3 {})",
            self.report.faces,
            self.seconds,
            self.skipped.len(),
            self.model_path.display(),
            &self.model_blake3[..16.min(self.model_blake3.len())]
        )
    }
}

/// A model trained on the expert rules' landmarks must be used with the
/// thresholds it was trained with.
fn check_model_expert(
    model: Option<&TrainedModel>,
    expert: &crate::landmarks::expert::ExpertParams,
    path: &Path,
) -> Result<()> {
    let Some(trained) = model.and_then(|m| m.expert.as_ref()) else {
        return Ok(());
    };
    let diff = expert.differences(trained);
    if diff.is_empty() {
        return Ok(());
    }
    Err(Error::invalid(
        path.display().to_string(),
        format!(
            "the landmark model was trained on the expert rules' landmarks with other [landmarks.expert] thresholds than the recipe's ({}): set the recipe's to the model's, or retrain it with `build-corpus train` (or delete it)",
            diff.iter()
                .map(|(k, ours, theirs)| format!("{k}: recipe {ours}, model {theirs}"))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    ))
}

/// The model must be relative to this reference's landmarks.
fn check_model_reference(
    model: Option<&TrainedModel>,
    reference: &Landmarks,
    path: &Path,
) -> Result<()> {
    let Some(m) = model else { return Ok(()) };
    for (n, p) in &m.reference_landmarks.0 {
        let same = reference
            .get(*n)
            .is_some_and(|q| crate::mesh::dist(*p, q) < 1e-6);
        if !same {
            return Err(Error::invalid(
                path.display().to_string(),
                format!(
                    "the landmark model was trained against another reference (its {} differs); \
                     retrain it with `build-corpus train` or set landmarks.model",
                    n.as_str()
                ),
            ));
        }
    }
    Ok(())
}

/// The training report as Markdown: cross-validated true-positive rates
/// per landmark and classifier, as in the thesis's table 4.1.
pub fn train_markdown(report: &TrainReport, blake3: &str) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "# Landmark model\n\nblake3 `{blake3}`; {} training faces; colour {}.\n\n",
        report.faces,
        if report.colour {
            "used".to_string()
        } else {
            format!(
                "not used ({})",
                report.colour_note.clone().unwrap_or_default()
            )
        }
    );
    s.push_str("Cross-validated true-positive rates (%, folds grouped by face; class 0: not the landmark, class 1: the landmark), as in thesis table 4.1");
    if report.landmarks.len() > crate::landmarks::trained::TRAINED.len() {
        s.push_str(
            "; the rows after the six eye corners and nostrils are expert landmarks refined by classifiers of their own (`[train] refine`; their clusters surround the expert point, so the seed spread does not apply to them)",
        );
    }
    s.push_str(":\n\n");
    s.push_str("| landmark | faces | positives | negatives | seed spread (mm) | MLP class 0 | MLP class 1 | MLP average | AdaBoost class 0 | AdaBoost class 1 | AdaBoost average |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    let cv = |c: &Option<crate::learn::CvReport>| match c {
        Some(c) => format!(
            "{:.1} | {:.1} | {:.1}",
            100.0 * c.tpr[0],
            100.0 * c.tpr[1],
            100.0 * c.average
        ),
        None => "- | - | -".into(),
    };
    for l in &report.landmarks {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {} | {} |",
            l.name.as_str(),
            l.faces,
            l.positives,
            l.negatives,
            l.seed_spread_mm,
            cv(&l.cv_mlp),
            cv(&l.cv_adaboost)
        );
    }
    if let Some(sh) = &report.shape {
        let _ = writeln!(
            s,
            "\nShape model (`[train.shape]`): {} landmarks, {} modes from the ground truth of {} training faces; mode standard deviations {} mm. Online, a landmark more than {} mm from the fit is detected again around the fit's prediction (at most {} per face).",
            sh.params.landmarks.len(),
            sh.modes.len(),
            sh.faces,
            sh.variances
                .iter()
                .map(|v| format!("{:.2}", v.sqrt()))
                .collect::<Vec<_>>()
                .join(", "),
            sh.params.threshold_mm,
            sh.params.max_flagged
        );
    }
    if !report.expert_offsets.is_empty() {
        s.push_str("\nLearnt offsets added to the expert landmarks online (`[train] expert_offsets`; per axis, the median of ground truth minus expert point over the training faces; mm, canonical frame: x the subject's right, y toward the viewer, z up):\n\n| landmark | faces | x | y | z |\n|---|---:|---:|---:|---:|\n");
        for o in &report.expert_offsets {
            let [x, y, z] = o.offset_mm;
            let _ = writeln!(
                s,
                "| {} | {} | {x:+.2} | {y:+.2} | {z:+.2} |",
                o.name.as_str(),
                o.faces
            );
        }
    }
    s
}

/// The most worker threads a build, a training run or a one-scan command
/// accepts (`--threads`, [`BuildOptions::threads`]).
pub const MAX_THREADS: usize = 1024;

/// A pool of `threads` workers (default: one per core) for a build or a
/// training run; from 1 to [`MAX_THREADS`].
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if !(1..=MAX_THREADS).contains(&n) {
            return Err(Error::invalid(
                "threads",
                format!("{n} worker threads: give 1 to {MAX_THREADS}"),
            ));
        }
        builder = builder.num_threads(n);
    }
    builder
        .build()
        .map_err(|e| Error::invalid("threads", e.to_string()))
}

/// Trains the landmark model of `plan` from the faces of its train split
/// that have landmark files, and writes it to `plan.model` with its
/// report (`<model>.report.md`, `.report.json`).
pub fn train(plan: &Plan, opts: &BuildOptions) -> Result<TrainOutcome> {
    if plan.mode == InputMode::Stress {
        return Err(Error::invalid(
            plan.recipe_path.display().to_string(),
            "a stress benchmark's faces are test faces and are never trained on: train the model \
             with its own recipe (e.g. recipes/sfm.toml) and name it in [landmarks] model",
        ));
    }
    let pool = thread_pool(opts.threads)?;
    let (_lock, notes) = crate::corpus::own::hold(&plan.output, &plan.cache, "train")?;
    for n in notes.iter().filter(|_| !opts.quiet) {
        eprintln!("note: {n}");
    }
    pool.install(|| {
        if let Some(m) = ensure_input(plan)? {
            if !opts.quiet {
                eprintln!("{m}");
            }
        }
        let faces = discover(plan)?;
        let (reference, reference_key) = load_reference(plan)?;
        let cache = Cache::at(&plan.cache);
        train_in_pool(plan, opts, &faces, &reference, &reference_key, &cache)
    })
}

/// What `build-corpus train --if-missing` did: the input generated when the
/// recipe generates it (and it was not there), then the landmark model
/// trained when the recipe detects with one and it is not there; `None`
/// for the model when none was needed or it was there. The first job of a
/// sharded build (`docs/scaling.md`), since a shard does neither.
pub fn train_if_missing(
    plan: &Plan,
    opts: &BuildOptions,
) -> Result<(Option<String>, Option<TrainOutcome>)> {
    if plan.detects() && plan.trained && !plan.model.is_file() {
        // Training generates the input first (and says so); a stress
        // benchmark's is refused there, with what to do instead.
        return Ok((None, Some(train(plan, opts)?)));
    }
    let pool = thread_pool(opts.threads)?;
    let (_lock, _) = crate::corpus::own::hold(&plan.output, &plan.cache, "train")?;
    let generated = pool.install(|| ensure_input(plan))?;
    Ok((generated, None))
}

/// A training face's scan, features and (with detected control) expert
/// landmarks, or why it was skipped.
type TrainInput = std::result::Result<
    (
        PreparedScan,
        crate::geometry::features::VertexFeatures,
        Option<Landmarks>,
    ),
    String,
>;

fn train_in_pool(
    plan: &Plan,
    opts: &BuildOptions,
    faces: &[FaceInput],
    reference: &Reference,
    reference_key: &StageKey,
    cache: &Cache,
) -> Result<TrainOutcome> {
    let model = ModelInfo::none(plan);
    let chosen: Vec<&FaceInput> = faces
        .iter()
        .filter(|f| split_of(&f.id, plan.split.seed, plan.split.test_fraction) == "train")
        .collect();
    let pb = Progress::new(chosen.len(), opts, "train");
    let ctx = Ctx {
        plan,
        cache,
        reference,
        reference_key,
        anchors: &[],
        model: &model,
        progress: &pb,
    };
    let need_hks = !plan.train.hks_steps.is_empty();
    let prepared: Vec<(String, TrainInput)> = chosen
        .par_iter()
        .map(|f| {
            let r = (|| {
                let (src, bytes, lm, lm_ok, truth) = hash_inputs(f).map_err(|e| e.to_string())?;
                if !lm_ok {
                    return Err("no landmark file (training needs ground truth)".to_string());
                }
                let mut computed = Vec::new();
                let fr = front(&ctx, f, (&src, &lm, &truth), &bytes, lm_ok, &mut computed)
                    .map_err(|e| e.to_string())?;
                let a = fr.features.ok_or("the features stage did not run")?;
                let mut feats = if need_hks {
                    a.features.expand()
                } else {
                    a.features.expand_local()
                };
                // The expert rules see the features as online (with the
                // HKS steps they read), whatever the descriptor needs.
                let control = match plan.train.control_source {
                    ControlSource::Truth => None,
                    ControlSource::Detected => {
                        let full;
                        let seen = if need_hks {
                            &feats
                        } else {
                            full = a.features.expand();
                            &full
                        };
                        Some(
                            crate::landmarks::expert::expert_landmarks(
                                &fr.scan.mesh,
                                seen,
                                fr.scan.mm_per_unit,
                                &plan.expert,
                            )
                            .map_err(|e| e.to_string())?
                            .landmarks,
                        )
                    }
                };
                feats.dir1 = Vec::new();
                feats.dir2 = Vec::new();
                Ok((fr.scan, feats, control))
            })();
            pb.face_done();
            pb.stage("", "idle");
            (f.id.clone(), r)
        })
        .collect();
    pb.finish();
    let mut skipped = Vec::new();
    let mut ok = Vec::new();
    for (id, r) in &prepared {
        match r {
            Ok(x) => ok.push((id, x)),
            Err(e) => skipped.push((id.clone(), e.clone())),
        }
    }
    let training: Vec<TrainingFace> = ok
        .iter()
        .map(|(id, (scan, feats, control))| TrainingFace {
            id,
            mesh: &scan.mesh,
            features: feats,
            landmarks: &scan.landmarks,
            control: control.as_ref(),
        })
        .collect();
    if training.is_empty() {
        return Err(Error::invalid(
            plan.model.display().to_string(),
            "no training face: the train split has no scan with a landmark file; add landmark files, \
             point landmarks.model to a trained model, or set landmarks.trained = false",
        ));
    }
    if !opts.quiet {
        eprintln!("training on {} faces", training.len());
    }
    let t = Instant::now();
    // Cross-validation folds are grouped by face: never more than faces.
    let mut params = plan.train.clone();
    if params.cv_folds > training.len() {
        params.cv_folds = if training.len() >= 2 {
            training.len()
        } else {
            0
        };
        if !opts.quiet {
            eprintln!(
                "only {} training faces: {} cross-validation folds instead of {}",
                training.len(),
                params.cv_folds,
                plan.train.cv_folds
            );
        }
    }
    let (mut m, report) = crate::landmarks::trained::train(
        &reference.mesh,
        &reference.landmarks,
        &training,
        &params,
    )?;
    // A model whose control came from the rules carries their thresholds.
    if params.control_source == ControlSource::Detected {
        m.expert = Some(plan.expert);
    }
    let seconds = t.elapsed().as_secs_f64();
    if let Some(dir) = plan.model.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    m.save(&plan.model)?;
    let (hash, _) = hash_file(&plan.model)?;
    let markdown = train_markdown(&report, &hash);
    let base = plan.model.with_extension("");
    io::write_atomic(&base.with_extension("report.md"), markdown.as_bytes())?;
    let json = serde_json::to_vec_pretty(&report)
        .map_err(|e| Error::invalid("train report", e.to_string()))?;
    io::write_atomic(&base.with_extension("report.json"), &json)?;
    Ok(TrainOutcome {
        model_path: plan.model.clone(),
        model_blake3: hash,
        report,
        markdown,
        skipped,
        seconds,
    })
}

/// Builds (or updates) the corpus that `plan` describes; with
/// `opts.shard`, computes one shard's faces into the cache instead
/// ([`build_shard`]).
///
/// The build holds the output folder's lock throughout, writes only into a
/// folder it made, and publishes all or nothing; when no face is accepted
/// (or, with `strict`, any face is rejected) it fails and keeps the
/// previous corpus.
pub fn build(plan: &Plan, opts: &BuildOptions) -> Result<BuildSummary> {
    if let Some(shard) = opts.shard {
        return build_shard(plan, opts, shard);
    }
    let start = Instant::now();
    let pool = thread_pool(opts.threads)?;
    let (_lock, notes) = crate::corpus::own::hold(&plan.output, &plan.cache, "build")?;
    let mut s = pool.install(|| build_in_pool(plan, opts, start))?;
    s.warnings.splice(0..0, notes);
    Ok(s)
}

/// One shard of a build split over machines: shard `index` of `count`
/// (`--shard I/N`, counted from 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Shard {
    /// Which shard, `0..count`.
    pub index: u32,
    /// How many shards.
    pub count: u32,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || {
            format!(
                "`{s}` is not a shard: give I/N, shard I of N counted from 0 (0/3, 1/3, 2/3), with N from 1 to {}",
                crate::limits::MAX_SHARDS
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || count > crate::limits::MAX_SHARDS || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard of `count` that face `id` belongs to: the first eight bytes
/// of blake3(`id`) as a little-endian number, modulo `count`. It depends on
/// the face's id alone, so adding scans (or editing one) moves no other
/// face to another shard.
pub fn shard_of(id: &str, count: u32) -> u32 {
    let h = blake3::hash(id.as_bytes());
    let mut b = [0u8; 8];
    b.copy_from_slice(&h.as_bytes()[..8]);
    (u64::from_le_bytes(b) % u64::from(count.max(1))) as u32
}

/// Computes the faces of one shard into the stage cache and writes no
/// corpus (the plain build after every shard, the merge, publishes it).
///
/// Shards run at once on many machines: a shard takes no lock (its cache
/// writes are content-addressed and atomic), never generates input and
/// never trains (its siblings would each do it): a generated input or a
/// landmark model that is not there yet is an error that says to run
/// `build-corpus train RECIPE --if-missing` first.
pub fn build_shard(plan: &Plan, opts: &BuildOptions, shard: Shard) -> Result<BuildSummary> {
    let start = Instant::now();
    let pool = thread_pool(opts.threads)?;
    if plan.cache.starts_with(&plan.output) {
        crate::corpus::own::claim(&plan.output, "corpus.output")?;
    } else {
        crate::corpus::own::claim_cache(&plan.cache)?;
    }
    pool.install(|| {
        if !input_ready(plan) {
            return Err(Error::invalid(
                plan.folder.display().to_string(),
                format!(
                    "the recipe's {:?} input is not generated yet, and a shard never generates it \
                     (its siblings would each do so): run `build-corpus train {} --if-missing` \
                     once first (the first job `build-corpus slurm` submits)",
                    plan.mode,
                    plan.recipe_path.display()
                ),
            ));
        }
        let all = discover(plan)?;
        let faces: Vec<FaceInput> = all
            .into_iter()
            .filter(|f| shard_of(&f.id, shard.count) == shard.index)
            .collect();
        let shared = Shared::load(plan, opts, &[], false)?;
        if !opts.quiet {
            eprintln!(
                "shard {shard}: {} of the scans in {} ({} threads), into the cache {}",
                faces.len(),
                plan.folder.display(),
                rayon::current_num_threads(),
                plan.cache.display()
            );
        }
        let records = shared.run(plan, &faces, opts);
        let mut summary = tally(&records);
        summary.shard = Some(shard);
        summary.warnings = shared.cache.warnings();
        summary.seconds = start.elapsed().as_secs_f64();
        Ok(summary)
    })
}

/// True when the recipe's input needs no generating: a folder of scans,
/// or generated input whose stamp is current.
pub fn input_ready(plan: &Plan) -> bool {
    match plan.mode {
        InputMode::Folder => true,
        InputMode::Synth => stamp_current(plan, "synth", &plan.synth),
        InputMode::Sfm => stamp_current(plan, "sfm", &plan.sfm),
        InputMode::Stress => stamp_current(plan, "stress", &plan.stress),
    }
}

/// The cache entries (stage folder and key) that the current faces of
/// `plan` use: every stage of every face as the build keys it, and, when
/// the build trains its landmark model, the training run's (whose features
/// are keyed without the model). Reads every scan (to hash it); with
/// generated input that is not there yet, an error (nothing would be kept).
pub fn cache_entries(plan: &Plan) -> Result<(BTreeSet<(String, StageKey)>, usize)> {
    if !input_ready(plan) {
        return Err(Error::invalid(
            plan.folder.display().to_string(),
            "the recipe's input is not generated, so its faces' cache entries cannot be told: \
             build it (or `build-corpus train RECIPE --if-missing`) first",
        ));
    }
    let faces = discover(plan)?;
    let (_, reference_key) = load_reference(plan)?;
    let none = ModelInfo::none(plan);
    let trains = plan.detects() && plan.trained;
    let model = if trains && plan.model.is_file() {
        ModelInfo::load(plan, &plan.model)?
    } else {
        ModelInfo::none(plan)
    };
    let per_face: Vec<Result<Vec<(&'static str, StageKey)>>> = faces
        .par_iter()
        .map(|f| {
            let (src, _, lm, _, truth) = hash_inputs(f)?;
            let (src, lm, truth) = (StageKey(src), StageKey(lm), StageKey(truth));
            let mut e = stage_keys(plan, &src, &lm, &truth, &reference_key, &model).entries();
            if trains && split_of(&f.id, plan.split.seed, plan.split.test_fraction) == "train" {
                e.extend(stage_keys(plan, &src, &lm, &truth, &reference_key, &none).entries());
            }
            Ok(e)
        })
        .collect();
    let mut keep = BTreeSet::new();
    for e in per_face {
        // A scan that cannot be read has no entries.
        for (stage, key) in e.unwrap_or_default() {
            keep.insert((stage.to_string(), key));
        }
    }
    Ok((keep, faces.len()))
}

/// The error of a build that publishes nothing: `why`, then the rejected
/// faces with their reasons (the first 20).
fn kept(plan: &Plan, why: String, rejected: &[(String, String)]) -> Error {
    let mut m = why;
    for (id, r) in rejected.iter().take(20) {
        m.push_str(&format!("\n  rejected {id}: {r}"));
    }
    if rejected.len() > 20 {
        m.push_str(&format!("\n  ... and {} more", rejected.len() - 20));
    }
    m.push_str("\nnothing was published: the previous corpus (if any) was kept");
    Error::invalid(plan.output.display().to_string(), m)
}

/// The landmark model a build detects with (none when it does not): the
/// recipe's model file, trained first from the train split when it is not
/// there and `may_train` (a shard may not), and checked against the
/// reference and the recipe's expert rules.
fn build_model(
    plan: &Plan,
    opts: &BuildOptions,
    faces: &[FaceInput],
    reference: &Reference,
    reference_key: &StageKey,
    cache: &Cache,
    may_train: bool,
) -> Result<ModelInfo> {
    let say = |s: String| {
        if !opts.quiet {
            eprintln!("{s}");
        }
    };
    if !(plan.detects() && plan.trained) {
        return Ok(ModelInfo::none(plan));
    }
    if !plan.model.is_file() && plan.mode == InputMode::Stress {
        // Its faces are test faces: a benchmark never trains on them.
        return Err(Error::invalid(
            plan.model.display().to_string(),
            "the stress benchmark evaluates a trained model and never trains one: train it \
             first (for recipes/stress.toml: `build-corpus train recipes/sfm.toml`), or set \
             [landmarks] model to an existing model, or trained = false for the expert rules alone",
        ));
    }
    if !plan.model.is_file() {
        if !may_train {
            return Err(Error::invalid(
                plan.model.display().to_string(),
                format!(
                    "no landmark model here, and a shard never trains one (its siblings would each \
                     train it): train it once first with `build-corpus train {} --if-missing` (the \
                     first job `build-corpus slurm` submits)",
                    plan.recipe_path.display()
                ),
            ));
        }
        say(format!(
            "no landmark model at {}: training one from the train split",
            plan.model.display()
        ));
        let t = train_in_pool(plan, opts, faces, reference, reference_key, cache)?;
        say(t.summary());
    }
    let m = ModelInfo::load(plan, &plan.model)?;
    check_model_reference(m.model.as_ref(), &reference.landmarks, &plan.model)?;
    check_model_expert(m.model.as_ref(), &plan.expert, &plan.model)?;
    if let Some(tm) = &m.model {
        // The cross-validation folds may have been capped at the faces.
        let mut trained_with = tm.params.clone();
        trained_with.cv_folds = plan.train.cv_folds;
        if trained_with != plan.train {
            say(format!(
                "warning: the landmark model {} was trained with other [train] settings than \
                 the recipe's; it is used as it is: retrain it with `build-corpus train` (or \
                 delete it) to apply the recipe's",
                plan.model.display()
            ));
        }
    }
    Ok(m)
}

/// What every face of a build (or a shard) shares, loaded once.
struct Shared {
    reference: Reference,
    reference_key: StageKey,
    anchors: Vec<Anchor>,
    cache: Cache,
    model: ModelInfo,
}

impl Shared {
    /// The reference, its landmark anchors, the cache and the landmark
    /// model ([`build_model`]: trained from `faces` when missing and
    /// `may_train`).
    fn load(
        plan: &Plan,
        opts: &BuildOptions,
        faces: &[FaceInput],
        may_train: bool,
    ) -> Result<Self> {
        let (reference, reference_key) = load_reference(plan)?;
        let anchors = crate::landmarks::anchor(&reference.landmarks, &reference.mesh)?;
        let cache = Cache::at(&plan.cache);
        let model = build_model(
            plan,
            opts,
            faces,
            &reference,
            &reference_key,
            &cache,
            may_train,
        )?;
        Ok(Shared {
            reference,
            reference_key,
            anchors,
            cache,
            model,
        })
    }

    /// `faces` through every stage ([`run_faces`]).
    fn run(&self, plan: &Plan, faces: &[FaceInput], opts: &BuildOptions) -> Vec<FaceRecord> {
        let ctx = Ctx {
            plan,
            cache: &self.cache,
            reference: &self.reference,
            reference_key: &self.reference_key,
            anchors: &self.anchors,
            model: &self.model,
            progress: &Progress::new(faces.len(), opts, "faces"),
        };
        run_faces(&ctx, faces, opts.quiet)
    }
}

/// Every face through [`run_face`], in parallel, with the progress display
/// (or, when stderr is not a terminal, one plain line per face).
fn run_faces(ctx: &Ctx, faces: &[FaceInput], quiet: bool) -> Vec<FaceRecord> {
    let pb = ctx.progress;
    let plain = !quiet && !std::io::stderr().is_terminal();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let records: Vec<FaceRecord> = faces
        .par_iter()
        .map(|f| {
            let r = run_face(ctx, f);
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
            pb.face_done();
            pb.stage("", "idle");
            r
        })
        .collect();
    pb.finish();
    records
}

/// The counts, stage times, warnings and frames of a build's faces.
fn tally(records: &[FaceRecord]) -> BuildSummary {
    let mut summary = BuildSummary::default();
    for r in records {
        if !r.read_warnings.is_empty() {
            summary
                .read_warnings
                .push((r.input.id.clone(), r.read_warnings.clone()));
        }
        if let Some(f) = &r.frame {
            summary
                .frames
                .entry(f.axes())
                .or_default()
                .push(r.input.id.clone());
        }
        // A face counts as computed when any of its stages ran here
        // (accepted or rejected), else as reused.
        if r.computed.is_empty() {
            summary.reused += 1;
        } else {
            summary.computed += 1;
        }
        summary.cache_bytes += r.cache_bytes;
        match &r.outcome {
            Ok(_) => {
                summary.faces_ok += 1;
            }
            Err(e) => summary.rejected.push((r.input.id.clone(), e.clone())),
        }
        for st in &r.computed {
            let t = r.ms.iter().find(|t| t.stage == *st).map_or(0.0, |t| t.ms);
            *summary.stage_ms.entry(st.to_string()).or_insert(0.0) += t;
            *summary.stage_runs.entry(st.to_string()).or_insert(0) += 1;
        }
    }
    summary
}

fn build_in_pool(plan: &Plan, opts: &BuildOptions, start: Instant) -> Result<BuildSummary> {
    let say = |s: String| {
        if !opts.quiet {
            eprintln!("{s}");
        }
    };
    if let Some(m) = ensure_input(plan)? {
        say(m);
    }
    let faces = discover(plan)?;
    if faces.is_empty() {
        return Err(Error::invalid(
            plan.folder.display().to_string(),
            format!("no file matches input.glob = \"{}\"", plan.glob),
        ));
    }
    let shared = Shared::load(plan, opts, &faces, true)?;
    say(format!(
        "building {} {} from {} scans in {} ({} threads)",
        plan.name,
        plan.version,
        faces.len(),
        plan.folder.display(),
        rayon::current_num_threads()
    ));
    let records = shared.run(plan, &faces, opts);
    let mut summary = tally(&records);
    if let Some(n) = opts.merge {
        summary.missing = missing_by_shard(&records, n);
    }
    if summary.faces_ok == 0 {
        let why = format!(
            "no face was accepted: all {} scans were rejected",
            summary.rejected.len()
        );
        return Err(kept(plan, why, &summary.rejected));
    }
    if opts.strict && !summary.rejected.is_empty() {
        let why = format!(
            "{} scan(s) rejected and --strict is set",
            summary.rejected.len()
        );
        return Err(kept(plan, why, &summary.rejected));
    }
    say("writing the corpus".into());
    summary.model =
        crate::corpus::write_corpus(plan, &shared.cache, &shared.reference, &records)?.line();
    summary.warnings = shared.cache.warnings();
    summary
        .warnings
        .extend(shared.reference.prior.as_ref().and_then(|p| p.warning()));
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// For the merge of `count` shards: the faces this build had to compute,
/// by the shard that should have computed them (shards with none left out).
fn missing_by_shard(records: &[FaceRecord], count: u32) -> Vec<(u32, Vec<String>)> {
    let mut by: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    for r in records.iter().filter(|r| !r.computed.is_empty()) {
        by.entry(shard_of(&r.input.id, count))
            .or_default()
            .push(r.input.id.clone());
    }
    by.into_iter().collect()
}
