//! Automatic landmarks of one face, the way the build finds them: the
//! expert rules for 10 ([`super::expert`], thesis 3.2.3), then the trained
//! detector for the eye corners and nostrils ([`super::trained`], thesis
//! 4.2.2) seeded by the expert landmarks, then the learnt offsets and the
//! refining classifiers of expert landmarks (`[train] expert_offsets`,
//! `[train] refine`; not in the thesis; with `[train] refined_seeds` these
//! two come first and the refined landmarks seed the detector), then the
//! shape model's check and
//! the second detection of what it flags (`[train.shape]`; not in the
//! thesis), then the sanity check
//! ([`super::expert::sanity`]). A face whose landmarks fail the check is
//! reported by the caller instead of being registered.

use super::expert::{self, ExpertParams, MouthRule};
use super::shape::Flagged;
use super::trained::{self, DetectedLandmark, TrainedModel};
use super::{pose, LandmarkName, Landmarks};
use crate::error::Result;
use crate::geometry::features::VertexFeatures;
use crate::mesh::{self, Mesh};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What detection found on one face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaceLandmarks {
    /// Every landmark found (mm, the scan's canonical frame).
    pub landmarks: Landmarks,
    /// The rule that found the mouth corners.
    pub mouth: MouthRule,
    /// Landmarks the expert rules left out, with the reason.
    pub missing: Vec<(LandmarkName, String)>,
    /// The trained detector's details (empty without a model).
    pub trained: Vec<DetectedLandmark>,
    /// Why the trained detector did not run, when a model was given but it failed.
    pub trained_error: Option<String>,
    /// Landmarks far from where a similarity transform of the reference's
    /// landmarks puts them (name, residual in mm): left out of the
    /// registration.
    pub outliers: Vec<(LandmarkName, f64)>,
    /// Landmarks the model's shape check flagged (`[train.shape]`), each
    /// detected again around the point the shape model predicts (or, for
    /// a landmark without a classifier, moved to that point on the surface).
    #[serde(default)]
    pub reshaped: Vec<Flagged>,
    /// Problems the sanity check found (empty: the landmarks are plausible).
    pub problems: Vec<String>,
    /// The frame check's finding ([`super::frame_check`]): the face looks
    /// turned in its declared frame (also the first of `problems`).
    #[serde(default)]
    pub frame: Option<String>,
    /// The pose search's finding ([`super::pose`]), when it ran.
    #[serde(default)]
    pub pose: Option<PoseReport>,
    /// ms of the expert rules (and the pose search).
    pub ms_expert: f64,
    /// ms of the trained detector.
    pub ms_trained: f64,
}

/// What the pose search found on one face, and what detection did with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseReport {
    /// The rotation's angle (degrees) from the average face's upright
    /// frame to the scan as declared.
    pub angle_deg: f64,
    /// Angle (degrees) between the face's up and the declared up.
    pub up_deg: f64,
    /// Trimmed RMS distance (mm) of the average face's fit.
    pub rms_mm: f64,
    /// The best fit near the declared frame (mm), when there is one.
    pub declared_rms_mm: Option<f64>,
    /// Whether the face was turned upright for the rules and the detector
    /// (its landmarks turned back into the scan's frame).
    pub corrected: bool,
    /// Whether the declared frame was refused.
    pub wrong_frame: bool,
    /// ms of the search.
    pub ms: f64,
}

/// The heat-kernel steps (of `steps`) that detection reads: the expert
/// rules' and the model's.
pub fn hks_steps_used(
    expert: &ExpertParams,
    model: Option<&TrainedModel>,
    steps: usize,
) -> Vec<usize> {
    let mut s = expert::hks_steps_used(expert, steps);
    if let Some(m) = model {
        s.extend(m.params.hks_steps.iter().copied());
    }
    s.sort_unstable();
    s.dedup();
    s.retain(|&k| k < steps);
    s
}

/// Landmarks of `found` that no similarity transform of `reference` (the
/// reference's landmarks) brings within `max_residual_mm`: the worst is
/// dropped and the fit repeated until every remaining one fits or only 4
/// remain. Returns the dropped names with their residuals, worst first.
pub fn shape_outliers(
    found: &Landmarks,
    reference: &Landmarks,
    max_residual_mm: f64,
) -> Vec<(LandmarkName, f64)> {
    let mut names = reference.shared_names(found);
    let mut out = Vec::new();
    while names.len() > 4 {
        let src: Vec<[f64; 3]> = names.iter().filter_map(|n| reference.get(*n)).collect();
        let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| found.get(*n)).collect();
        let Ok(t) = crate::geometry::tps::umeyama(&src, &dst, None) else {
            break;
        };
        let (worst, res) = names
            .iter()
            .zip(src.iter().zip(&dst))
            .map(|(n, (p, q))| {
                let m = crate::geometry::tps::apply_linear(&t, *p);
                (*n, crate::mesh::dist(m, *q))
            })
            .fold((names[0], -1.0), |a, b| if b.1 > a.1 { b } else { a });
        if res <= max_residual_mm {
            break;
        }
        out.push((worst, res));
        names.retain(|n| *n != worst);
    }
    out
}

/// Detects the six trained landmarks seeded by `control`, writing them
/// into `landmarks` and their details into `details`; returns the error
/// that stopped it, if any.
fn detect_six(
    model: &TrainedModel,
    reference_landmarks: &Landmarks,
    source: &trained::Source,
    control: &Landmarks,
    landmarks: &mut Landmarks,
    details: &mut Vec<DetectedLandmark>,
) -> Option<String> {
    let opts = trained::DetectOptions::of(model);
    match trained::detect_in(model, reference_landmarks, source, control, &opts) {
        Ok(d) => {
            for (n, p) in &d.landmarks.0 {
                landmarks.insert(*n, *p);
            }
            details.extend(d.details);
            None
        }
        Err(err) => Some(err.to_string()),
    }
}

/// [`trained::offsets_and_refine`], the picks appended to `details`;
/// returns the refinement's error, if any.
fn offsets_and_refine(
    model: &TrainedModel,
    source: &trained::Source,
    landmarks: &mut Landmarks,
    details: &mut Vec<DetectedLandmark>,
    refine: bool,
) -> Option<String> {
    match trained::offsets_and_refine(model, source, landmarks, refine) {
        Ok(picks) => {
            details.extend(picks);
            None
        }
        Err(err) => Some(err.to_string()),
    }
}

/// Checks `landmarks` with the model's `shape` model and detects each
/// flagged landmark again around its predicted point: with its classifier
/// (replacing its entry in `details`), or, without one, by moving it to
/// the closest surface point of the prediction.
fn reshape(
    model: &TrainedModel,
    shape: &super::shape::ShapeModel,
    source: &trained::Source,
    mesh: &Mesh,
    landmarks: &mut Landmarks,
    details: &mut [DetectedLandmark],
) -> Result<Vec<Flagged>> {
    let flagged = shape.check(landmarks)?;
    let opts = trained::DetectOptions::of(model);
    let mut surface = None;
    for f in &flagged {
        match trained::redetect_in(model, source, f.name, f.predicted, &opts)? {
            // The second pick is kept only when it lies closer to the
            // prediction than the first (a pick that wanders off again is
            // dropped; a wrong prediction is not caught by this).
            Some(d) => {
                let before = landmarks
                    .get(f.name)
                    .map_or(f64::INFINITY, |p| mesh::dist(p, f.predicted));
                if mesh::dist(d.position, f.predicted) < before {
                    landmarks.insert(f.name, d.position);
                    if let Some(old) = details.iter_mut().find(|o| o.name == f.name) {
                        *old = d;
                    }
                }
            }
            None => {
                let s =
                    surface.get_or_insert_with(|| crate::geometry::spatial::SurfaceScan::new(mesh));
                landmarks.insert(f.name, s.snap(f.predicted));
            }
        }
    }
    Ok(flagged)
}

/// Finds the landmarks of `mesh` (canonical frame, mm, smoothed and spike
/// free) from its `features`. `mm_per_unit` is the face's height;
/// `reference_landmarks` are the landmarks of the reference the model was
/// trained against (the model checks them).
///
/// With `expert_params.pose` the pose search runs first
/// ([`super::pose`]): with `pose_correct`, a face tilted by more than
/// `pose_min_deg` is turned upright about its centroid (positions, normals and principal
/// directions; mm per unit measured again), detected, and its landmarks
/// turned back; a face whose up lies more than `pose_max_deg` from the
/// declared up is detected as declared and, with `frame_check`, its
/// landmarks fail with the reason first in `problems` (and in `frame`).
pub fn detect_face(
    mesh: &Mesh,
    features: &VertexFeatures,
    mm_per_unit: f64,
    expert_params: &ExpertParams,
    model: Option<(&TrainedModel, &Landmarks)>,
    shape: Option<(&Landmarks, f64)>,
) -> Result<FaceLandmarks> {
    if !expert_params.pose {
        return detect_in_frame(mesh, features, mm_per_unit, expert_params, model, shape);
    }
    let t = Instant::now();
    let params = expert_params.pose_params();
    let found = pose::estimate(
        mesh,
        &features.normals,
        &pose::front_tips(mesh),
        params.max_deg,
    );
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let Some(found) = found else {
        return detect_in_frame(mesh, features, mm_per_unit, expert_params, model, shape);
    };
    // A wrong frame is refused only with the frame check on; without it
    // such a face is detected as declared (never turned by more than
    // `pose_max_deg`).
    let wrong = expert_params.frame_check && found.wrong_frame(&params);
    let correction = if expert_params.pose_correct {
        found.correction(&params)
    } else {
        None
    };
    let report = PoseReport {
        angle_deg: found.angle_deg,
        up_deg: found.up_deg,
        rms_mm: found.rms_mm,
        declared_rms_mm: found.declared_rms_mm,
        corrected: correction.is_some(),
        wrong_frame: wrong,
        ms,
    };
    let mut out = match correction {
        Some(r) => {
            let centre = mesh::centroid(&mesh.positions);
            let (m, f) = pose::turned(mesh, features, &r, centre);
            let mm = crate::geometry::normalise::unit_height_scale(&m).unwrap_or(mm_per_unit);
            let mut out = detect_in_frame(&m, &f, mm, expert_params, model, shape)?;
            let back = pose::transpose(r);
            let undo = |p: [f64; 3]| pose::turn_about(&back, centre, p);
            out.landmarks = out.landmarks.map(undo);
            for d in &mut out.trained {
                d.position = undo(d.position);
            }
            for f in &mut out.reshaped {
                f.predicted = undo(f.predicted);
            }
            out
        }
        None => detect_in_frame(mesh, features, mm_per_unit, expert_params, model, shape)?,
    };
    if wrong {
        let why = found.describe(&params);
        out.problems.insert(0, why.clone());
        out.frame = Some(why);
    }
    out.ms_expert += ms;
    out.pose = Some(report);
    Ok(out)
}

/// [`detect_face`] in the frame as given (no pose search).
fn detect_in_frame(
    mesh: &Mesh,
    features: &VertexFeatures,
    mm_per_unit: f64,
    expert_params: &ExpertParams,
    model: Option<(&TrainedModel, &Landmarks)>,
    shape: Option<(&Landmarks, f64)>,
) -> Result<FaceLandmarks> {
    let t = Instant::now();
    let e = expert::expert_landmarks(mesh, features, mm_per_unit, expert_params)?;
    let frame = expert_params
        .frame_check
        .then(|| super::frame_check::check(mesh, features, mm_per_unit, expert_params, &e))
        .flatten();
    let ms_expert = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let mut landmarks = e.landmarks.clone();
    // One source per face: the detector and the refinement share its
    // depth map and incidence.
    let source = model.map(|(m, _)| trained::Source::of(m, mesh, features));
    let mut details = Vec::new();
    let mut trained_error = None;
    if let (Some((m, reference_landmarks)), Some(source)) = (model, &source) {
        if m.params.refined_seeds {
            // The refined expert landmarks seed the six.
            trained_error = offsets_and_refine(m, source, &mut landmarks, &mut details, true);
            if trained_error.is_none() {
                let control = landmarks.clone();
                let mut six = Vec::new();
                trained_error = detect_six(
                    m,
                    reference_landmarks,
                    source,
                    &control,
                    &mut landmarks,
                    &mut six,
                );
                details.splice(0..0, six);
            }
        } else {
            // The rules' points seed the six (as in training); the learnt
            // offsets and the refinement move them afterwards.
            trained_error = detect_six(
                m,
                reference_landmarks,
                source,
                &e.landmarks,
                &mut landmarks,
                &mut details,
            );
            let refine_ok = trained_error.is_none();
            if let Some(err) =
                offsets_and_refine(m, source, &mut landmarks, &mut details, refine_ok)
            {
                trained_error = Some(err);
            }
        }
    }
    // Then the shape model flags landmarks far from its fit, and each is
    // detected again around the point the fit predicts.
    let mut reshaped = Vec::new();
    if let (Some((m, _)), Some(source), None) = (model, &source, &trained_error) {
        if let Some(shape) = &m.shape {
            match reshape(m, shape, source, mesh, &mut landmarks, &mut details) {
                Ok(r) => reshaped = r,
                Err(err) => trained_error = Some(err.to_string()),
            }
        }
    }
    let ms_trained = t.elapsed().as_secs_f64() * 1e3;
    let mut problems: Vec<String> = frame.iter().cloned().collect();
    problems.extend(expert::sanity(&landmarks));
    // A trained detector that cannot run leaves its 6 landmarks out (the
    // face is registered on the expert landmarks); it is not implausible.
    let mut missing = e.missing;
    let found_trained = details.iter().any(|d| trained::TRAINED.contains(&d.name));
    if let (Some(err), false) = (&trained_error, found_trained) {
        for n in trained::TRAINED {
            missing.push((n, format!("trained detector: {err}")));
        }
    }
    let outliers = match shape {
        Some((reference, max)) => shape_outliers(&landmarks, reference, max),
        None => Vec::new(),
    };
    let shared = shape.map_or(0, |(r, _)| r.shared_names(&landmarks).len());
    if shared > 0 && 2 * outliers.len() > shared {
        problems.push(format!(
            "{} of {shared} landmarks lie more than {:.0} mm from a similarity transform of the reference's ({}): the face does not look like a face in the canonical frame (check input.up and input.front)",
            outliers.len(),
            shape.map_or(0.0, |s| s.1),
            outliers
                .iter()
                .map(|(n, r)| format!("{} {r:.0} mm", n.as_str()))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(FaceLandmarks {
        landmarks,
        mouth: e.mouth,
        missing,
        trained: details,
        trained_error,
        outliers,
        reshaped,
        problems,
        frame,
        pose: None,
        ms_expert,
        ms_trained,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn face() -> Landmarks {
        let mut l = Landmarks::new();
        for (k, n) in LandmarkName::ALL.iter().enumerate() {
            let a = k as f64 * 0.7;
            l.insert(*n, [40.0 * a.cos(), 10.0 * (k % 3) as f64, 60.0 * a.sin()]);
        }
        l
    }

    #[test]
    fn a_moved_landmark_is_an_outlier_and_a_similar_face_has_none() {
        let reference = face();
        // A rotated, scaled, shifted copy fits exactly.
        let moved = reference.map(|p| [1.1 * p[2] + 5.0, 1.1 * p[1] - 3.0, -1.1 * p[0] + 7.0]);
        assert!(shape_outliers(&moved, &reference, 1.0).is_empty());
        // One landmark 40 mm off is found, and only it.
        let mut bad = moved.clone();
        let p = bad.get(LandmarkName::Nasion).unwrap();
        bad.insert(LandmarkName::Nasion, [p[0], p[1] + 40.0, p[2]]);
        let o = shape_outliers(&bad, &reference, 10.0);
        assert_eq!(o.len(), 1);
        assert_eq!(o[0].0, LandmarkName::Nasion);
        assert!(o[0].1 > 30.0, "{o:?}");
    }
}
