//! The stage library: the stages of one face (prepare: ingest, clean,
//! normalise, the frame; despike; smooth; the face check; features;
//! register and measure), with the reference and landmark loading they
//! need. The build ([`super`]) and the one-scan commands
//! ([`crate::single`]) run the same functions.

use crate::corpus::cache::StageKey;
use crate::corpus::record::{
    stage_time, FaceInput, FaceResult, FaceShape, FaceSummary, FeatureArtefact, StageTime,
    StepStats,
};
use crate::error::{Error, RejectCode, Result};
use crate::frame::FrameTransform;
use crate::geometry::features::{self, CompactFeatures, FeatureParams};
use crate::geometry::spatial::SurfaceIndex;
use crate::geometry::spikes::{self, DespikeParams, DespikeReport};
use crate::geometry::{normalise, smooth};
use crate::io::{self, landmarks as lmio};
use crate::landmarks::detect::FaceLandmarks;
use crate::landmarks::pose::{self, FrameFound};
use crate::landmarks::{Anchor, LandmarkName, Landmarks};
use crate::measure;
use crate::mesh::clean::{self, CleanReport};
use crate::mesh::Mesh;
use crate::recipe::Plan;
use crate::register::gates::{self, GateMetrics, GateParams};
use crate::register::icp::RayCounts;
use crate::register::{self, Reference};
use crate::stats::Stats;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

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

/// Reads a landmark file and converts it with the axes of `frame`, in the file's units.
pub fn read_landmarks(path: &Path, frame: &FrameTransform) -> Result<Landmarks> {
    let f = lmio::read(path)?;
    let t = frame.in_units(f.units);
    Ok(f.landmarks.map(|p| t.apply(p)))
}

/// What loading the reference reads of a recipe: its two files, their
/// frame, the refit's sample count and the shape model that guides the
/// registration (if any).
#[derive(Debug, Clone)]
pub struct ReferenceParams {
    /// The reference mesh.
    pub mesh: PathBuf,
    /// Its landmark file.
    pub landmarks: PathBuf,
    /// The frame and units of both.
    pub frame: FrameTransform,
    /// The refit's samples on the reference (`register.refit.samples`).
    pub samples: usize,
    /// The shape model prior (`register.prior.model`) and how many of its
    /// components to use.
    pub prior: Option<(PathBuf, usize)>,
}

impl ReferenceParams {
    /// The reference parameters of `plan`.
    pub fn of(plan: &Plan) -> ReferenceParams {
        ReferenceParams {
            mesh: plan.reference_mesh.clone(),
            landmarks: plan.reference_landmarks.clone(),
            frame: plan.reference_frame,
            samples: plan.register.refit.samples,
            prior: plan
                .register_prior
                .as_ref()
                .map(|m| (m.path.clone(), plan.register.prior.components)),
        }
    }
}

/// Loads the reference (canonical frame, mm) with its landmarks, and the
/// key its stage outputs hang from.
pub fn load_reference(params: &ReferenceParams) -> Result<(Reference, StageKey)> {
    let (mh, _) = hash_file(&params.mesh)?;
    let (lh, _) = hash_file(&params.landmarks)?;
    let mut mesh = io::read_mesh(&params.mesh, None, &io::ReadOptions::default())?;
    for p in &mut mesh.positions {
        *p = params.frame.apply(*p);
    }
    let lms = read_landmarks(&params.landmarks, &params.frame)?;
    let key = StageKey::new(
        &[&StageKey(mh), &StageKey(lh)],
        "reference",
        1,
        &(params.frame.rows, params.frame.mm_per_unit, params.samples),
    );
    let reference = Reference::new(mesh, lms, params.samples).map_err(|e| {
        Error::input(
            format!(
                "{} (landmarks {})",
                params.mesh.display(),
                params.landmarks.display()
            ),
            e.to_string(),
        )
    })?;
    let reference = match &params.prior {
        None => reference,
        Some((path, components)) => {
            let file = crate::shape_model::file::read(path)?;
            let prior = register::prior::ModelPrior::new(
                file,
                &reference.mesh,
                &reference.landmarks,
                *components,
            )
            .map_err(|e| e.within("register.prior.model"))?;
            reference.with_prior(prior)
        }
    };
    Ok((reference, key))
}

/// What the ingest, clean and normalise stages read of a recipe: the
/// scans' format, read limits and frame, the cleaning, whether each scan's
/// frame is searched (`input.up = "auto"`) and whether a scan may come
/// without landmarks (they are detected).
#[derive(Debug, Clone)]
pub struct IngestParams {
    /// The scans' format (`None`: from each file's extension).
    pub format: Option<io::Format>,
    /// The read limits and index base.
    pub read: io::ReadOptions,
    /// The scans' declared frame and units.
    pub frame: FrameTransform,
    /// `[clean]`.
    pub clean: clean::CleanParams,
    /// Each scan's frame is searched (after the declared one is applied).
    pub frame_auto: bool,
    /// A scan without a landmark file is kept (its landmarks are detected).
    pub landmarks_optional: bool,
}

impl IngestParams {
    /// The ingest parameters of `plan`.
    pub fn of(plan: &Plan) -> IngestParams {
        IngestParams {
            format: plan.format,
            read: plan.read,
            frame: plan.frame,
            clean: plan.clean.clone(),
            frame_auto: plan.frame_auto,
            landmarks_optional: plan.detects(),
        }
    }
}

/// Ingest, clean, normalise and smooth one scan whose file bytes were
/// already read (to hash them).
pub fn prepare(
    params: &IngestParams,
    face: &FaceInput,
    scan_bytes: &[u8],
    lm_bytes_ok: bool,
    n_reference: usize,
) -> Result<PreparedScan> {
    let t = Instant::now();
    let (raw, report) =
        io::parse_mesh_with_report(scan_bytes, &face.path, params.format, &params.read)
            .map_err(|e| e.at_stage(RejectCode::Read))?;
    let landmarks = if lm_bytes_ok {
        read_landmarks(&face.landmarks, &params.frame)
            .map_err(|e| e.at_stage(RejectCode::LandmarkFile))?
    } else if params.landmarks_optional {
        Landmarks::new()
    } else {
        return Err(Error::input(
            face.landmarks.display().to_string(),
            "the scan's landmark file is missing (set input.landmarks in the recipe, or landmarks.source = \"detect\")",
        )
        .at_stage(RejectCode::LandmarkFile));
    };
    let truth = match &face.truth {
        Some(p) => {
            let m = io::read_mesh(p, None, &io::ReadOptions::default())
                .map_err(|e| e.at_stage(RejectCode::Truth))?;
            if m.n_vertices() != n_reference {
                return Err(Error::input(
                    p.display().to_string(),
                    format!(
                        "ground truth has {} vertices; the reference has {n_reference}",
                        m.n_vertices()
                    ),
                )
                .at_stage(RejectCode::Truth));
            }
            Some(m.positions.iter().map(|q| params.frame.apply(*q)).collect())
        }
        None => None,
    };
    let mut mesh = raw;
    for p in &mut mesh.positions {
        *p = params.frame.apply(*p);
    }
    let ms_ingest = t.elapsed().as_secs_f64() * 1e3;
    let mut p = prepare_mesh(mesh, landmarks, &params.clean, &face.path)
        .map_err(|e| e.at_stage(RejectCode::Clean))?;
    p.truth = truth;
    p.ms[0].ms = ms_ingest;
    p.read_warnings = report.warnings;
    if params.frame_auto {
        p = orient_stage(p, &face.path).map_err(|e| e.at_stage(RejectCode::Frame))?;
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
        return Err(Error::input(
            path.display().to_string(),
            "no triangles are left after cleaning (the file holds no usable surface)",
        ));
    }
    let ms_clean = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let mm_per_unit = normalise::unit_height_scale(&cleaned.mesh).ok_or_else(|| {
        Error::input(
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
        Error::input(
            path.display().to_string(),
            format!(
                "the frame search (input.up = \"auto\") needs at least 100 vertices, not {}; give input.up and input.front (--up, --front)",
                scan.mesh.n_vertices()
            ),
        )
    })?;
    let turn = FrameTransform::new(found.up, found.front, 1.0)
        .map_err(|e| Error::input(path.display().to_string(), e.into_message()))?;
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
        Error::input(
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
        Some(why) => Err(Error::input(path.display().to_string(), why)),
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
        .map_err(|e| e.within(format!("{}: features", path.display())))?;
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
    let landmarks = &registration_landmarks(scan, detected, use_only);
    let index = SurfaceIndex::new(&scan.mesh).map_err(|e| e.within(path.display().to_string()))?;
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
        .map_err(|e| e.within(path.display().to_string()))?;
    let t = Instant::now();
    let covered = scan
        .truth
        .as_ref()
        .map(|t| measure::covered(t, &index, 2.0));
    let (steps, final_distance) = step_stats(&reg, scan, &index, covered.as_deref());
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

/// The landmarks a face is registered from: its file's, or the detected
/// ones the recipe lets the registration use (`use_only`), less the shape
/// check's outliers.
fn registration_landmarks(
    scan: &PreparedScan,
    detected: Option<&FaceLandmarks>,
    use_only: Option<&[LandmarkName]>,
) -> Landmarks {
    let landmarks = detected.map_or(&scan.landmarks, |d| &d.landmarks);
    // Detected landmarks: those the recipe lets the registration use, less
    // the shape check's outliers.
    match detected {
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
    }
}

/// The distances after every step of the registration `reg` (and, with
/// dense truth, the correspondence errors over the `covered` vertices),
/// and the final per-vertex distances.
fn step_stats(
    reg: &register::Registration,
    scan: &PreparedScan,
    index: &SurfaceIndex,
    covered: Option<&[bool]>,
) -> (Vec<StepStats>, Vec<Option<f64>>) {
    let mut steps = Vec::new();
    let phases = reg.phases();
    // The last snapshot is the registered face: its distances are the
    // final ones too, computed once.
    let mut final_distance = Vec::new();
    // Each snapshot's closest points bound the next one's search.
    let mut before: Option<(&[[f64; 3]], Vec<measure::Closest>)> = None;
    for (k, snap) in reg.snapshots.iter().enumerate() {
        let (phase, iteration) = phases[k];
        let rays = (iteration > 0).then(|| reg.rays[iteration as usize - 1]);
        let found = measure::closest_distances(
            snap,
            index,
            before.as_ref().map(|(p, f)| (*p, f.as_slice())),
        );
        let d = measure::over_scan(&found, index);
        before = Some((snap, found));
        let surface = Stats::of(&d.iter().flatten().copied().collect::<Vec<f64>>());
        if k + 1 == reg.snapshots.len() {
            final_distance = d;
        }
        let truth = match (&scan.truth, covered) {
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
    (steps, final_distance)
}

/// Hex blake3 of a file, or an I/O error naming it.
pub fn hash_file(path: &Path) -> Result<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok((blake3::hash(&bytes).to_hex().to_string(), bytes))
}
