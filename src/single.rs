//! One-scan operations behind `build-corpus register`.
//!
//! [`register_scan`] runs exactly the stages the build runs on a face
//! (ingest, clean, normalise, despike, smooth, TPS, refit, ICP, measure; see
//! [`crate::pipeline`]) on one scan and one reference, without a recipe or
//! a cache, and returns the registered face in the *scan's* frame and
//! units: the reference's vertex count, order and triangles, so that
//! `out[i] - truth[i]` is a correspondence error in the scan's units. The
//! build writes the same positions, rounded the same way (f32), in the
//! canonical frame; for a scan already in it (+z up, +y front, mm) the two
//! OFF files are byte-identical. The build's quality gates
//! ([`crate::register::gates`]) apply: a registration that fails them is an
//! error naming every failed gate, and nothing is returned to write.
//!
//! [`score_real_scan`] scores one of the real scans with landmark files
//! ([`REAL_SCANS`]: menpo3d's james and MeshMonk's DemoFace_10K) through
//! the one-scan detection the `detect` command runs (for the tests).

use crate::anatomy::{LandmarkName, Landmarks};
use crate::corpus::record::{StageTime, StepStats};
use crate::error::{Error, Result};
use crate::frame::{FrameTransform, Orientation, Units};
use crate::geometry::features::FeatureParams;
use crate::geometry::smooth::TaubinParams;
use crate::geometry::spikes::DespikeParams;
use crate::io;
use crate::landmarks::detect::{self, FaceLandmarks};
use crate::landmarks::expert::ExpertParams;
use crate::landmarks::face_check::FaceCheckParams;
use crate::landmarks::pose::{self, FrameFound};
use crate::landmarks::trained::TrainedModel;
use crate::mesh::clean::CleanParams;
use crate::mesh::Mesh;
use crate::pipeline;
use crate::register::gates::{self, GateMetrics, GateParams};
use crate::register::icp::RayCounts;
use crate::register::{Reference, RegisterParams};
use crate::stats::Stats;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to register and how: the files, and the settings.
#[derive(Debug, Clone)]
pub struct RegisterRequest {
    /// The scan (any supported format).
    pub scan: PathBuf,
    /// The scan's landmark file; `None` detects them (expert rules, and the
    /// trained detector when `settings.model` is given).
    pub landmarks: Option<PathBuf>,
    /// The reference mesh.
    pub reference: PathBuf,
    /// The reference's landmark file (default: `<reference>.landmarks.json` beside it).
    pub reference_landmarks: Option<PathBuf>,
    /// How to register.
    pub settings: RegisterSettings,
}

/// How to register a scan: everything of a [`RegisterRequest`] but the
/// meshes and landmarks ([`register_meshes`] takes those already read).
#[derive(Debug, Clone)]
pub struct RegisterSettings {
    /// The trained landmark model (for detection).
    pub model: Option<PathBuf>,
    /// A shape model of corpus faces registered on this reference (a
    /// corpus folder, its `model/` or its `.npz`) that guides the
    /// registration ([`crate::register::prior`]).
    pub model_prior: Option<PathBuf>,
    /// Feature parameters (for detection).
    pub features: FeatureParams,
    /// Expert-rule thresholds (for detection).
    pub expert: ExpertParams,
    /// The shape check's largest residual (mm, for detection).
    pub max_residual_mm: f64,
    /// The axes of both meshes ([`Orientation::Auto`]: each mesh's found
    /// by the frame search).
    pub orientation: Orientation,
    /// The meshes' units.
    pub units: Units,
    /// Registration parameters.
    pub params: RegisterParams,
    /// Cleaning parameters.
    pub clean: CleanParams,
    /// Smoothing parameters.
    pub smooth: TaubinParams,
    /// Spike-removal parameters.
    pub despike: DespikeParams,
    /// The face check before landmarking and registration.
    pub face_check: FaceCheckParams,
    /// The quality gates (with `enabled = false` they are measured and
    /// reported, and reject nothing).
    pub gates: GateParams,
}

impl RegisterSettings {
    /// The settings `build-corpus register` runs with (and the Python
    /// package's `register`), before its `--model`, `--model-prior`,
    /// `--up/--front`, `--units` and `--preset`: the default preset, the
    /// canonical frame in mm, default features, expert rules, cleaning
    /// and face check, a 20 mm shape-check residual; `smooth_iterations`
    /// Taubin rounds, `despike_iterations` spike-removal rounds, the face
    /// and frame checks when `face_check` (its parts and mirror when
    /// `face_parts`) and the quality gates enforced when `gates`.
    pub fn command_line(
        smooth_iterations: u32,
        despike_iterations: usize,
        face_check: bool,
        face_parts: bool,
        gates: bool,
    ) -> RegisterSettings {
        RegisterSettings {
            model: None,
            model_prior: None,
            features: Default::default(),
            expert: ExpertParams {
                frame_check: face_check,
                ..Default::default()
            },
            max_residual_mm: 20.0,
            orientation: Orientation::canonical(),
            units: Units::Mm,
            params: RegisterParams::default(),
            clean: Default::default(),
            smooth: TaubinParams {
                iterations: smooth_iterations,
                ..Default::default()
            },
            despike: DespikeParams {
                iterations: despike_iterations,
                ..Default::default()
            },
            face_check: FaceCheckParams {
                enabled: face_check,
                parts: face_parts,
            },
            gates: GateParams {
                enabled: gates,
                ..Default::default()
            },
        }
    }
}

/// A mesh already read (from a file, or handed over in memory), with the
/// name messages give it.
#[derive(Debug, Clone)]
pub struct MeshInput {
    /// The mesh, in its own frame and units.
    pub mesh: Mesh,
    /// What the reader read (default for a mesh handed over in memory).
    pub read: io::ReadReport,
    /// The name errors and reports give it: its path, or a name the caller chose.
    pub name: PathBuf,
}

impl MeshInput {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<MeshInput> {
        let (mesh, read) = io::read_mesh_with_report(path, None, &io::ReadOptions::default())?;
        Ok(MeshInput {
            mesh,
            read,
            name: path.to_path_buf(),
        })
    }
}

/// Landmarks already read, in the frame of their mesh and in `units`, with
/// the name messages give them.
#[derive(Debug, Clone)]
pub struct LandmarkInput {
    /// The points.
    pub landmarks: Landmarks,
    /// Their unit.
    pub units: Units,
    /// The name errors give them: their file, or a name the caller chose.
    pub name: PathBuf,
}

impl LandmarkInput {
    /// Reads the landmark file `path` (schemas/landmarks.md).
    pub fn read(path: &Path) -> Result<LandmarkInput> {
        let f = io::landmarks::read(path)?;
        Ok(LandmarkInput {
            landmarks: f.landmarks,
            units: f.units,
            name: path.to_path_buf(),
        })
    }

    /// The points in the canonical frame and mm, turned by `frame`'s axes
    /// (as [`pipeline::read_landmarks`] does with a file).
    fn canonical(&self, frame: &FrameTransform) -> Landmarks {
        let t = frame.in_units(self.units);
        self.landmarks.map(|p| t.apply(p))
    }
}

/// The `--report` of a registration.
#[derive(Debug, Clone, Serialize)]
pub struct RegisterReport {
    /// The scan.
    pub scan: String,
    /// The reference.
    pub reference: String,
    /// The scan's frame as the search found it (`--up auto`).
    pub frame: Option<FrameFound>,
    /// The reference's frame as the search found it (`--up auto`).
    pub reference_frame: Option<FrameFound>,
    /// Landmarks used by the spline.
    pub landmarks_used: Vec<LandmarkName>,
    /// What detection found (when the landmarks were detected; canonical
    /// frame, mm).
    pub detected: Option<FaceLandmarks>,
    /// Surface distance (and, never here, truth error) after every step, mm.
    pub steps: Vec<StepStats>,
    /// The final surface distance, mm.
    pub distance: Stats,
    /// Ray outcomes summed over the ICP iterations.
    pub rays: RayCounts,
    /// Wall time per stage, ms.
    pub ms: std::collections::BTreeMap<String, f64>,
    /// What the reader read from the scan, kept and dropped.
    pub read: io::ReadReport,
    /// The quality gates' metrics.
    pub gates: GateMetrics,
    /// The gates the registration failed (empty: it passed; listed but not
    /// enforced when the gates are off).
    pub gates_failed: Vec<String>,
    /// Things to know that did not stop it (a small guiding model).
    pub warnings: Vec<String>,
}

/// Registers the reference onto one scan; returns the registered face in
/// the scan's frame and units, and the report.
pub fn register_scan(req: &RegisterRequest) -> Result<(Mesh, RegisterReport)> {
    let t = Instant::now();
    let scan = MeshInput::read(&req.scan)?;
    let landmarks = req
        .landmarks
        .as_deref()
        .map(LandmarkInput::read)
        .transpose()?;
    let ms_ingest = t.elapsed().as_secs_f64() * 1e3;
    let reference = MeshInput::read(&req.reference)?;
    let ref_lm_path = req
        .reference_landmarks
        .clone()
        .unwrap_or_else(|| req.reference.with_extension("landmarks.json"));
    let reference_landmarks = LandmarkInput::read(&ref_lm_path)?;
    register_meshes(
        scan,
        landmarks,
        reference,
        reference_landmarks,
        &req.settings,
        ms_ingest,
    )
}

/// [`register_scan`] on meshes and landmarks already read: the same
/// stages, the same result for the same values. `ms_ingest` is the time
/// the caller took to read the scan (the report's `ingest`).
pub fn register_meshes(
    scan: MeshInput,
    landmarks: Option<LandmarkInput>,
    reference: MeshInput,
    reference_landmarks: LandmarkInput,
    settings: &RegisterSettings,
    ms_ingest: f64,
) -> Result<(Mesh, RegisterReport)> {
    let req = settings;
    let frame = req
        .orientation
        .transform(req.units.mm())
        .map_err(|e| Error::setting("--up/--front", e.into_message()))?;
    let t = Instant::now();
    let MeshInput {
        mesh: mut scan,
        read,
        name: scan_name,
    } = scan;
    scan.validate(&scan_name.display().to_string())?;
    for p in &mut scan.positions {
        *p = frame.apply(*p);
    }
    let given = landmarks.is_some();
    let landmarks = match &landmarks {
        Some(l) => l.canonical(&frame),
        None => Landmarks::new(),
    };
    let ms_ingest = ms_ingest + t.elapsed().as_secs_f64() * 1e3;
    let reference_name = reference.name.display().to_string();
    let (reference, reference_found) =
        reference_in_frame(reference, &reference_landmarks, frame, req)?;
    let anchors = crate::landmarks::anchor(&reference.landmarks, &reference.mesh)?;
    let mut prepared = pipeline::prepare_mesh(scan, landmarks, &req.clean, &scan_name)?;
    prepared.ms[0].ms = ms_ingest;
    if req.orientation.is_auto() {
        prepared = pipeline::orient_stage(prepared, &scan_name)?;
    }
    // The frame the registered face is written back in: the scan's.
    let frame = scan_frame(&prepared, frame, req.units)?;
    let prepared = pipeline::despike_stage(prepared, &req.despike);
    let mut prepared = pipeline::smooth_stage(prepared, &req.smooth);
    pipeline::face_check_stage(&prepared, &req.face_check, &scan_name)?;
    let detected = if given {
        None
    } else {
        Some(detect_for_registration(
            &mut prepared,
            req,
            &reference,
            &scan_name,
        )?)
    };
    let measured = pipeline::register_and_measure(
        &req.params,
        &req.gates,
        &reference,
        &anchors,
        &prepared,
        detected.as_ref(),
        Some(&crate::landmarks::default_registration_landmarks()),
        &scan_name,
    )?;
    let result = match measured {
        pipeline::Measured::Face(r) => r,
        pipeline::Measured::Refused(_, failures) => return Err(gate_error(&scan_name, &failures)),
    };
    let gates_failed = gates::check(&result.summary.gates, &req.gates);
    if !gates_failed.is_empty() && req.gates.enabled {
        return Err(gate_error(&scan_name, &gates_failed));
    }
    let gates_failed = gates::check(
        &result.summary.gates,
        &GateParams {
            enabled: true,
            ..req.gates.clone()
        },
    );
    let positions = result
        .shape
        .positions
        .iter()
        .map(|p| frame.invert(*p).map(|c| c as f32 as f64))
        .collect();
    let out = Mesh::new(positions, reference.mesh.triangles.clone());
    let s = &result.summary;
    let mut ms = std::collections::BTreeMap::new();
    for t in prepared.ms.iter().chain(&s.ms) {
        ms.insert(t.stage.clone(), t.ms);
    }
    let report = RegisterReport {
        scan: scan_name.display().to_string(),
        reference: reference_name,
        frame: prepared.frame,
        reference_frame: reference_found,
        landmarks_used: s.landmarks_used.clone(),
        detected,
        distance: s.steps.last().map(|st| st.surface).unwrap_or_default(),
        steps: s.steps.clone(),
        rays: s.rays,
        ms,
        read,
        gates: s.gates,
        gates_failed,
        warnings: reference
            .prior
            .as_ref()
            .and_then(|p| p.warning())
            .into_iter()
            .collect(),
    };
    Ok((out, report))
}

/// The reference `reference` (with `reference_landmarks`) in the
/// canonical frame: turned by the scans' `frame`, or with `--up auto` by
/// the frame found on it (returned too), its shape-model prior attached
/// when `settings` names one.
fn reference_in_frame(
    reference: MeshInput,
    reference_landmarks: &LandmarkInput,
    frame: FrameTransform,
    settings: &RegisterSettings,
) -> Result<(Reference, Option<FrameFound>)> {
    let req = settings;
    let MeshInput {
        mesh: mut reference_mesh,
        name: reference_name,
        ..
    } = reference;
    reference_mesh.validate(&reference_name.display().to_string())?;
    for p in &mut reference_mesh.positions {
        *p = frame.apply(*p);
    }
    // With `auto` the reference's frame is found as the scan's is.
    let (ref_frame, reference_found) = if req.orientation.is_auto() {
        let found = pose::estimate_frame(&reference_mesh, &reference_mesh.vertex_normals())
            .ok_or_else(|| {
                Error::input(
                    reference_name.display().to_string(),
                    "the frame search (--up auto) needs at least 100 vertices; give --up and --front",
                )
            })?;
        let turn = FrameTransform::new(found.up, found.front, 1.0)
            .map_err(|e| Error::input(reference_name.display().to_string(), e.into_message()))?;
        for p in &mut reference_mesh.positions {
            *p = turn.apply(*p);
        }
        let f = FrameTransform::new(found.up, found.front, req.units.mm())
            .map_err(|e| Error::input(reference_name.display().to_string(), e.into_message()))?;
        (f, Some(found))
    } else {
        (frame, None)
    };
    let ref_lm = reference_landmarks.canonical(&ref_frame);
    let reference =
        Reference::new(reference_mesh, ref_lm, req.params.refit.samples).map_err(|e| {
            Error::input(
                format!(
                    "{} (landmarks {})",
                    reference_name.display(),
                    reference_landmarks.name.display()
                ),
                e.to_string(),
            )
        })?;
    let reference = match &req.model_prior {
        None => reference,
        Some(path) => {
            let file = crate::shape_model::file::read(path)?;
            let prior = crate::register::prior::ModelPrior::new(
                file,
                &reference.mesh,
                &reference.landmarks,
                req.params.prior.components,
            )?;
            reference.with_prior(prior)
        }
    };
    Ok((reference, reference_found))
}

/// The landmarks of a scan given without them, detected as `detect` does
/// (the model's expert settings, the reference's landmarks as the shape
/// check); a set that fails the sanity check is an error.
fn detect_for_registration(
    prepared: &mut pipeline::PreparedScan,
    settings: &RegisterSettings,
    reference: &Reference,
    scan_name: &Path,
) -> Result<FaceLandmarks> {
    let req = settings;

    let model = req.model.as_deref().map(TrainedModel::load).transpose()?;
    let expert = model_expert(&req.expert, model.as_ref());
    let found = detect_prepared(
        prepared,
        &req.features,
        &expert,
        model.as_ref().map(|m| (m, &reference.landmarks)),
        Some((&reference.landmarks, req.max_residual_mm)),
        scan_name,
    )?;
    if !found.problems.is_empty() {
        return Err(Error::input(
            scan_name.display().to_string(),
            format!(
                "the detected landmarks fail the sanity check: {}; give --landmarks instead",
                found.problems.join("; ")
            ),
        ));
    }
    Ok(found)
}

/// The error of a registration the quality gates reject.
fn gate_error(scan: &Path, failures: &[String]) -> Error {
    Error::input(
        scan.display().to_string(),
        format!(
            "rejected by the quality gates, so the registered face is not written: {}",
            failures.join("; ")
        ),
    )
}

/// The `features` and `landmarks` stages on a prepared (despiked) scan, as
/// the build runs them; their times are appended to `prepared.ms`.
pub fn detect_prepared(
    prepared: &mut pipeline::PreparedScan,
    features: &FeatureParams,
    expert: &ExpertParams,
    model: Option<(&TrainedModel, &Landmarks)>,
    shape: Option<(&Landmarks, f64)>,
    path: &Path,
) -> Result<FaceLandmarks> {
    let steps = if features.hks.eigenpairs == 0 {
        0
    } else {
        features.hks.steps
    };
    let keep = detect::hks_steps_used(expert, model.map(|m| m.0), steps);
    let art = pipeline::features_stage(prepared, features, &keep, path)?;
    prepared.ms.push(StageTime {
        stage: "features".into(),
        ms: art.ms,
    });
    let found = detect::detect_face(
        &prepared.mesh,
        &art.features.expand(),
        prepared.mm_per_unit,
        expert,
        model,
        shape,
    )
    .map_err(|e| e.within(format!("{}: landmarks", path.display())))?;
    prepared.ms.push(StageTime {
        stage: "landmarks".into(),
        ms: found.ms_expert + found.ms_trained,
    });
    Ok(found)
}

/// The expert thresholds to detect with: the model's own when it carries
/// them (a model trained on the rules' landmarks, [`TrainedModel::expert`]),
/// with the request's frame-check and pose settings; else the request's.
pub fn model_expert(requested: &ExpertParams, model: Option<&TrainedModel>) -> ExpertParams {
    match model.and_then(|m| m.expert) {
        Some(e) => ExpertParams {
            frame_check: requested.frame_check,
            pose: requested.pose,
            pose_correct: requested.pose_correct,
            pose_min_deg: requested.pose_min_deg,
            pose_max_deg: requested.pose_max_deg,
            pose_margin: requested.pose_margin,
            ..e
        },
        None => *requested,
    }
}

/// What to detect on one scan (`build-corpus detect`).
#[derive(Debug, Clone)]
pub struct DetectRequest {
    /// The scan.
    pub scan: PathBuf,
    /// How to detect.
    pub settings: DetectSettings,
}

/// How to detect the landmarks of a scan: everything of a
/// [`DetectRequest`] but the scan ([`detect_mesh`] takes it already read).
#[derive(Debug, Clone)]
pub struct DetectSettings {
    /// The trained model (None: the expert rules' 10 landmarks only).
    pub model: Option<PathBuf>,
    /// The scan's axes ([`Orientation::Auto`]: found by the frame search).
    pub orientation: Orientation,
    /// The scan's units.
    pub units: Units,
    /// Cleaning parameters.
    pub clean: CleanParams,
    /// Smoothing parameters.
    pub smooth: TaubinParams,
    /// Spike-removal parameters.
    pub despike: DespikeParams,
    /// Feature parameters.
    pub features: FeatureParams,
    /// Expert-rule thresholds.
    pub expert: ExpertParams,
    /// The shape check's largest residual (mm; with a model).
    pub max_residual_mm: f64,
    /// The face check before landmarking.
    pub face_check: FaceCheckParams,
}

impl DetectSettings {
    /// The settings `build-corpus detect` runs with (and the Python
    /// package's `detect`), before its `--model`, `--up/--front` and
    /// `--units`: the canonical frame in mm, default cleaning, smoothing,
    /// spike removal, features and expert rules, a 20 mm shape-check
    /// residual; the face and frame checks when `face_check` (its parts and
    /// mirror when `face_parts`).
    pub fn command_line(face_check: bool, face_parts: bool) -> DetectSettings {
        DetectSettings {
            model: None,
            orientation: Orientation::canonical(),
            units: Units::Mm,
            clean: Default::default(),
            smooth: Default::default(),
            despike: Default::default(),
            features: Default::default(),
            expert: ExpertParams {
                frame_check: face_check,
                ..Default::default()
            },
            max_residual_mm: 20.0,
            face_check: FaceCheckParams {
                enabled: face_check,
                parts: face_parts,
            },
        }
    }
}

/// Detects the landmarks of one scan; returns them in the scan's frame
/// and units, and what detection found (canonical frame, mm).
pub fn detect_scan(req: &DetectRequest) -> Result<(Landmarks, FaceLandmarks)> {
    detect_scan_with_report(req).map(|d| (d.landmarks, d.found))
}

/// [`detect_scan`], also saying what the reader read from the scan, kept
/// and dropped.
pub fn detect_scan_with_report(req: &DetectRequest) -> Result<Detected> {
    detect_mesh(MeshInput::read(&req.scan)?, &req.settings)
}

/// [`detect_scan_with_report`] on a mesh already read: the same stages,
/// the same landmarks for the same values.
pub fn detect_mesh(scan: MeshInput, req: &DetectSettings) -> Result<Detected> {
    let frame = req
        .orientation
        .transform(req.units.mm())
        .map_err(|e| Error::setting("--up/--front", e.into_message()))?;
    let MeshInput {
        mesh: mut scan,
        read,
        name,
    } = scan;
    scan.validate(&name.display().to_string())?;
    for p in &mut scan.positions {
        *p = frame.apply(*p);
    }
    let mut prepared = pipeline::prepare_mesh(scan, Landmarks::new(), &req.clean, &name)?;
    if req.orientation.is_auto() {
        prepared = pipeline::orient_stage(prepared, &name)?;
    }
    let frame = scan_frame(&prepared, frame, req.units)?;
    let found_frame = prepared.frame;
    let prepared = pipeline::despike_stage(prepared, &req.despike);
    let mut prepared = pipeline::smooth_stage(prepared, &req.smooth);
    pipeline::face_check_stage(&prepared, &req.face_check, &name)?;
    let model = req.model.as_deref().map(TrainedModel::load).transpose()?;
    let expert = model_expert(&req.expert, model.as_ref());
    let found = detect_prepared(
        &mut prepared,
        &req.features,
        &expert,
        model.as_ref().map(|m| (m, &m.reference_landmarks)),
        model
            .as_ref()
            .map(|m| (&m.reference_landmarks, req.max_residual_mm)),
        &name,
    )?;
    if let Some(f) = &found.frame {
        return Err(Error::input(name.display().to_string(), f.clone()));
    }
    let out = found.landmarks.map(|p| frame.invert(p));
    Ok(Detected {
        landmarks: out,
        found,
        read,
        frame: found_frame,
    })
}

/// The transform from the scan's file to the canonical frame: `declared`,
/// or the axes the frame search found for it (`prepared.frame`), in
/// `units`.
fn scan_frame(
    prepared: &pipeline::PreparedScan,
    declared: FrameTransform,
    units: Units,
) -> Result<FrameTransform> {
    match &prepared.frame {
        Some(f) => FrameTransform::new(f.up, f.front, units.mm())
            .map_err(|e| Error::input("--up auto", e.into_message())),
        None => Ok(declared),
    }
}

/// What [`detect_scan_with_report`] found.
#[derive(Debug, Clone)]
pub struct Detected {
    /// The landmarks, in the scan's frame and units.
    pub landmarks: Landmarks,
    /// What detection found (canonical frame, mm).
    pub found: FaceLandmarks,
    /// What the reader read from the scan, kept and dropped.
    pub read: io::ReadReport,
    /// The frame the search found (`--up auto`).
    pub frame: Option<FrameFound>,
}

/// The `--report` of a detection: what detection found (canonical frame,
/// mm), what the reader read, and the frame the search found.
#[derive(Debug, Serialize)]
pub struct DetectReport<'a> {
    /// What detection found.
    #[serde(flatten)]
    pub found: &'a FaceLandmarks,
    /// What the reader read from the scan, kept and dropped.
    pub read: &'a io::ReadReport,
    /// The frame the search found (`--up auto`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<FrameFound>,
}

impl Detected {
    /// Its `--report`.
    pub fn report(&self) -> DetectReport<'_> {
        DetectReport {
            found: &self.found,
            read: &self.read,
            frame: self.frame,
        }
    }
}

/// Writes a report as pretty JSON.
pub fn write_report(path: &Path, report: &RegisterReport) -> Result<()> {
    let text =
        serde_json::to_string_pretty(report).map_err(|e| Error::output("report", e.to_string()))?;
    io::write_atomic(path, format!("{text}\n").as_bytes())
}

/// A real scan of the shared sample data with a landmark file (+y up,
/// +z front, mm, as both are stored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealScan {
    /// A short name.
    pub name: &'static str,
    /// The mesh, relative to the sample data folder.
    pub mesh: &'static str,
    /// Its landmark file, relative to the sample data folder.
    pub landmarks: &'static str,
}

/// The real scans with landmark files: menpo3d's `james.obj` (12
/// landmarks) and MeshMonk's `DemoFace_10K.obj` (5).
pub const REAL_SCANS: [RealScan; 2] = [
    RealScan {
        name: "james",
        mesh: "menpo3d/james.obj",
        landmarks: "menpo3d/james.landmarks.json",
    },
    RealScan {
        name: "DemoFace_10K",
        mesh: "meshmonk/DemoFace_10K.obj",
        landmarks: "meshmonk/DemoFace.landmarks.json",
    },
];

/// What detection found on a real scan, against its landmark file.
#[derive(Debug, Clone)]
pub struct RealScore {
    /// The scan's vertices.
    pub vertices: usize,
    /// Whether it has colour.
    pub colour: bool,
    /// Per landmark of the file (in [`LandmarkName::ALL`] order), the
    /// detected point minus the truth (mm, the scan's frame), or `None`
    /// when it was not detected.
    pub offsets: Vec<(LandmarkName, Option<[f64; 3]>)>,
    /// What detection reported (canonical frame).
    pub found: FaceLandmarks,
}

impl RealScore {
    /// The error of `name` (mm), if it has a truth and was detected.
    pub fn error(&self, name: LandmarkName) -> Option<f64> {
        self.offsets
            .iter()
            .find(|(n, _)| *n == name)
            .and_then(|(_, d)| d.map(crate::mesh::norm))
    }
}

/// Detects the landmarks of `scan` (in the sample data folder `samples`)
/// as `build-corpus detect` does, with the expert thresholds `expert` and,
/// when given, the trained `model`, and measures them against its file.
pub fn score_real_scan(
    samples: &std::path::Path,
    scan: &RealScan,
    model: Option<&std::path::Path>,
    expert: &ExpertParams,
) -> crate::Result<RealScore> {
    let mesh = samples.join(scan.mesh);
    let truth = crate::io::landmarks::read(&samples.join(scan.landmarks))?;
    let req = DetectRequest {
        scan: mesh.clone(),
        settings: DetectSettings {
            model: model.map(|m| m.to_path_buf()),
            orientation: crate::frame::Orientation::Declared(
                crate::frame::SignedAxis { axis: 1, sign: 1.0 },
                crate::frame::SignedAxis { axis: 2, sign: 1.0 },
            ),
            units: truth.units,
            clean: Default::default(),
            smooth: Default::default(),
            despike: Default::default(),
            features: Default::default(),
            expert: *expert,
            max_residual_mm: 20.0,
            // As `detect` runs it: a scan that is no face is refused.
            face_check: Default::default(),
        },
    };
    let raw = crate::io::read_mesh(&mesh, None, &Default::default())?;
    let (found, report) = detect_scan(&req)?;
    let mm = truth.units.mm();
    let offsets = LandmarkName::ALL
        .into_iter()
        .filter_map(|n| {
            let t = truth.landmarks.get(n)?;
            Some((
                n,
                found
                    .get(n)
                    .map(|p| crate::mesh::scale(crate::mesh::sub(p, t), mm)),
            ))
        })
        .collect();
    Ok(RealScore {
        vertices: raw.n_vertices(),
        colour: raw.colors.is_some(),
        offsets,
        found: report,
    })
}
