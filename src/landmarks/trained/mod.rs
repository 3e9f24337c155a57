//! The data-driven detector of the eye corners and nostrils (thesis 4.2).
//!
//! Offline ([`train`]): every training face is warped onto the reference by
//! a thin-plate spline through its control landmarks; the warped
//! ground-truth positions of each of the 6 [`TRAINED`] landmarks, averaged,
//! are the cluster seeds. Per landmark, the ground-truth vertex and its 4
//! nearest vertices are positives, the vertices between `beta` and `alpha`
//! times the face's diameter from the landmark are negatives; positives are
//! repeated to balance the classes, descriptors (hue, saturation, k1, k2,
//! Gaussian curvature, shape index, optionally heat-kernel steps) are
//! standardised with the training statistics, and an MLP and an AdaBoost
//! classifier are trained and cross-validated (grouped by face, table 4.1).
//!
//! Online ([`detect`]): the scan is warped onto the reference through its
//! control landmarks, the `cluster_size` scan vertices whose warped
//! positions lie nearest each seed form that landmark's cluster, the
//! classifier scores them and one point per cluster is picked
//! ([`Pick`]), reported in scan coordinates.
//!
//! Beyond the thesis (all off by default, each measured in
//! `recipes/sfm.toml`): relief rings in the descriptor
//! ([`Feature::Relief`], read from a [`DepthMap`]), per-landmark negative
//! bands ([`TrainParams::bands`]), more passes re-centred on the last pick
//! ([`TrainParams::recentre`]), learnt offsets of the expert landmarks and
//! classifiers that refine chosen expert landmarks around the rules' points
//! ([`TrainParams::refine`], [`refine`]), seeds from the refined landmarks
//! ([`TrainParams::refined_seeds`]), MLP ensembles (`mlp.ensemble`),
//! mirrored training samples ([`TrainParams::mirror`]), a shape model
//! of the landmarks ([`TrainParams::shape`], [`super::shape`]) and the
//! distance to the nearest hole in the descriptor
//! ([`TrainParams::hole_distance`]).
//!
//! Nearest-vertex queries are brute force over the vertex array (one pass
//! per landmark and face, partial selection with `select_nth_unstable`):
//! 6 passes over 65,000 vertices cost about a millisecond, so no k-d tree.

use crate::error::{Error, Location, Result};
use crate::geometry::depthmap::DepthMap;
use crate::geometry::features::VertexFeatures;
use crate::geometry::spatial::SurfaceIndex;
use crate::geometry::topology::{hole_vertices, VertexTriangles};
use crate::geometry::tps::{PolyPart, Tps};
use crate::landmarks::shape::{ShapeModel, ShapeParams};
use crate::landmarks::{LandmarkName, Landmarks};
use crate::learn::{
    self, AdaBoostParams, Classifier, ClassifierSpec, CvOptions, CvReport, MlpParams, Samples,
    Standardiser,
};
use crate::mesh::{self, Mesh};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cell::OnceCell;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Version of the model file layout; [`TrainedModel::load`] refuses others.
pub const FORMAT_VERSION: u32 = 1;

/// The 6 landmarks the classifiers detect, in this order.
pub const TRAINED: [LandmarkName; 6] = [
    LandmarkName::ExocanthionRight,
    LandmarkName::EndocanthionRight,
    LandmarkName::EndocanthionLeft,
    LandmarkName::ExocanthionLeft,
    LandmarkName::AlareRight,
    LandmarkName::AlareLeft,
];

/// The default control landmarks: the 10 found by the expert rules.
pub const EXPERT: [LandmarkName; 10] = [
    LandmarkName::ForeheadTop,
    LandmarkName::Nasion,
    LandmarkName::Pronasal,
    LandmarkName::Subnasal,
    LandmarkName::CheilionRight,
    LandmarkName::CheilionLeft,
    LandmarkName::Pogonion,
    LandmarkName::CervicalRight,
    LandmarkName::CervicalLeft,
    LandmarkName::CervicalCenter,
];

/// Fewest control landmarks the spline is fitted with.
pub const MIN_CONTROL: usize = 4;

/// One entry of the per-vertex descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// Colour hue in `[0, 1)`.
    Hue,
    /// Colour saturation.
    Saturation,
    /// Maximum principal curvature (1/mm).
    K1,
    /// Minimum principal curvature (1/mm).
    K2,
    /// Gaussian curvature (1/mm²).
    Gaussian,
    /// Shape index.
    ShapeIndex,
    /// Heat-kernel signature at this time-step index.
    Hks(usize),
    /// Relief: the front-most surface's height (along `+y`, toward the
    /// viewer) at a fixed offset in the `xz` plane, minus the vertex's
    /// height (mm). Entry `8 r + k` is ring `r` of [`TrainParams::relief`]
    /// in direction `k` (angle `k` x 45 degrees from `+x` toward `+z`).
    Relief(usize),
    /// Distance (mm) to the nearest vertex on the rim of a hole in the
    /// scan (a boundary loop other than the outer border, see
    /// [`hole_vertices`]), at most [`HOLE_MAX_MM`]: the eye
    /// corners and the corners of an open mouth lie at the ends of holes.
    HoleDistance,
}

/// The largest hole distance in the descriptor (mm): farther vertices, and
/// every vertex of a scan without holes, read this.
pub const HOLE_MAX_MM: f64 = 10.0;

/// Directions per relief ring.
pub const RELIEF_DIRECTIONS: usize = 8;

/// Grid spacing of the depth map the relief is read from (mm).
const RELIEF_CELL_MM: f64 = 0.5;

/// The negative-sample band: vertices whose distance from the landmark is
/// between `beta` and `alpha` times the face's diameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Band {
    /// Outer radius, as a fraction of the diameter.
    pub alpha: f64,
    /// Inner radius, as a fraction of the diameter.
    pub beta: f64,
}

/// Which trained classifier scores the clusters online.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClassifierChoice {
    /// The MLP (the thesis's choice, 4.4).
    #[default]
    Mlp,
    /// The AdaBoost ensemble.
    Adaboost,
}

/// Which landmarks of a training face the spline that places its ground
/// truth in reference space (the seeds) is fitted on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControlSource {
    /// The ground truth (thesis 4.2.1).
    #[default]
    Truth,
    /// The expert rules' landmarks, as online: the seeds then absorb the
    /// rules' systematic offsets.
    Detected,
}

/// How one point is picked from a scored cluster.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Pick {
    /// The cluster vertex of highest probability (nearest the seed on ties).
    MaxProbability,
    /// The probability-weighted centre of the cluster vertices classified
    /// as landmark (probability >= 0.5; all of them when none is), snapped
    /// to the closest point of the scan surface around the cluster (the
    /// triangles touching a cluster vertex).
    #[default]
    WeightedCentre,
}

/// Which landmarks train on their mirror partner's samples too
/// ([`TrainParams::mirror`]): `true` or `false` for every sided landmark,
/// or a list of landmarks.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Mirror {
    /// Every sided landmark (`true`) or none (`false`, the default).
    Every(bool),
    /// The listed landmarks only (each sided and classified).
    Only(Vec<LandmarkName>),
}

impl Default for Mirror {
    fn default() -> Self {
        Mirror::Every(false)
    }
}

impl Mirror {
    /// `false`, the default (not written to model files, so that they
    /// keep their bytes; an empty list is written as it is).
    fn is_default(&self) -> bool {
        *self == Mirror::Every(false)
    }

    /// No landmark is mirrored.
    pub fn is_off(&self) -> bool {
        match self {
            Mirror::Every(on) => !on,
            Mirror::Only(names) => names.is_empty(),
        }
    }

    /// Whether `name` trains on its partner's samples too (a landmark
    /// without a partner never does).
    pub fn covers(&self, name: LandmarkName) -> bool {
        name.mirror() != name
            && match self {
                Mirror::Every(on) => *on,
                Mirror::Only(names) => names.contains(&name),
            }
    }
}

/// Training and detection settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainParams {
    /// Negative band of the four eye corners (thesis: 0.025, 0.015).
    pub eye: Band,
    /// Negative band of the nostrils (thesis: 0.04, 0.03).
    pub nostril: Band,
    /// Positives besides the ground-truth vertex: its nearest vertices.
    pub neighbours: usize,
    /// Use hue and saturation when every training face has colours.
    pub use_colour: bool,
    /// Heat-kernel time-step indices added to the descriptor (empty = none;
    /// the faces' features must then carry HKS).
    pub hks_steps: Vec<usize>,
    /// Radii (mm) of the relief rings added to the descriptor, 8 offsets
    /// each (empty = none, the thesis's descriptor).
    pub relief: Vec<f64>,
    /// The classifier used online.
    pub classifier: ClassifierChoice,
    /// Train (and cross-validate) both kinds, not only `classifier`.
    pub train_both: bool,
    /// MLP settings.
    pub mlp: MlpParams,
    /// AdaBoost settings.
    pub adaboost: AdaBoostParams,
    /// Seed of every random choice.
    pub seed: u64,
    /// Cross-validation folds, grouped by face (0 = no cross-validation).
    pub cv_folds: usize,
    /// Scan vertices per cluster online.
    pub cluster_size: usize,
    /// How a cluster's point is picked online.
    pub pick: Pick,
    /// Passes after the first online: each scores the `cluster_size` scan
    /// vertices nearest the point the last pass picked (0 = the thesis's
    /// single pass around the seed).
    pub recentre: usize,
    /// Control landmarks of the spline (those present on both the face and
    /// the reference are used, at least [`MIN_CONTROL`]).
    pub control: Vec<LandmarkName>,
    /// Which landmarks of a training face the seeds' spline is fitted on.
    pub control_source: ControlSource,
    /// Expert landmarks that get classifiers of their own, trained like the
    /// 6 [`TRAINED`] ones: online, the `cluster_size` scan vertices nearest
    /// the expert point (after any learnt offset) are scored and one point
    /// is picked, which replaces the expert point (empty = none, the thesis).
    pub refine: Vec<LandmarkName>,
    /// Negative band of the refined landmarks.
    pub refine_band: Band,
    /// Per-landmark negative bands, overriding `eye`, `nostril` and
    /// `refine_band`.
    pub bands: BTreeMap<LandmarkName, Band>,
    /// Learn, for each expert landmark, the median offset from the expert
    /// rules' point to the ground truth over the training faces, and add it
    /// online (then snap to the surface): a calibration for data sets whose
    /// landmark definitions differ from the rules'. Needs
    /// `control_source = "detected"`.
    pub expert_offsets: bool,
    /// Polynomial part of the spline.
    pub tps_poly: PolyPart,
    /// Spline regularisation (mm; 0 interpolates).
    pub tps_lambda: f64,
    /// A statistical shape model of the ground-truth landmarks that checks
    /// each face's detected landmarks online; a flagged landmark is
    /// detected again around the model's prediction (see
    /// [`super::shape`]; `None`, the default: no check, the thesis).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeParams>,
    /// Train sided landmarks' classifiers on the other side too: the
    /// samples around the mirror landmark's ground truth, with their
    /// descriptors mirrored (relief directions reflected in x; curvatures,
    /// HKS, colour and the hole distance are unchanged by a reflection).
    /// Twice the samples of those landmarks (not in the thesis).
    #[serde(skip_serializing_if = "Mirror::is_default")]
    pub mirror: Mirror,
    /// Seed the six trained landmarks from a spline fitted on the refined
    /// expert landmarks (after the learnt offsets and the `refine`
    /// classifiers), in training as online, instead of the rules' raw
    /// points; online the refinement then runs before the six are
    /// detected. Needs `control_source = "detected"` and a `refine` list
    /// (not in the thesis).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub refined_seeds: bool,
    /// Add [`Feature::HoleDistance`] to the descriptor: how far each vertex
    /// lies from the rim of a hole (not in the thesis).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub hole_distance: bool,
}

impl Default for TrainParams {
    fn default() -> Self {
        TrainParams {
            eye: Band {
                alpha: 0.025,
                beta: 0.015,
            },
            nostril: Band {
                alpha: 0.04,
                beta: 0.03,
            },
            neighbours: 4,
            use_colour: true,
            hks_steps: Vec::new(),
            relief: Vec::new(),
            classifier: ClassifierChoice::Mlp,
            train_both: true,
            mlp: MlpParams::default(),
            adaboost: AdaBoostParams::default(),
            seed: 2018,
            cv_folds: 10,
            cluster_size: 100,
            pick: Pick::default(),
            recentre: 0,
            control: EXPERT.to_vec(),
            control_source: ControlSource::Truth,
            expert_offsets: false,
            refine: Vec::new(),
            refine_band: Band {
                alpha: 0.025,
                beta: 0.015,
            },
            bands: BTreeMap::new(),
            tps_poly: PolyPart::Similarity,
            tps_lambda: 0.0,
            shape: None,
            mirror: Mirror::default(),
            refined_seeds: false,
            hole_distance: false,
        }
    }
}

impl TrainParams {
    /// Checks the settings; the message names the field.
    pub fn validate(&self) -> Result<()> {
        let ctx = "trained landmark parameters";
        let named: Vec<(String, Band)> = [
            ("eye".to_string(), self.eye),
            ("nostril".to_string(), self.nostril),
            ("refine_band".to_string(), self.refine_band),
        ]
        .into_iter()
        .chain(self.bands.iter().map(|(n, b)| (format!("bands.{n}"), *b)))
        .collect();
        for (name, b) in named {
            if !(b.beta >= 0.0 && b.alpha > b.beta && b.alpha.is_finite()) {
                return Err(Error::invalid(
                    ctx,
                    format!(
                        "{name}: alpha = {}, beta = {}; need 0 <= beta < alpha (fractions of the face diameter)",
                        b.alpha, b.beta
                    ),
                ));
            }
        }
        if let Some(r) = self.relief.iter().find(|r| !(**r > 0.0 && r.is_finite())) {
            return Err(Error::invalid(
                ctx,
                format!("relief lists the radius {r}; give radii in mm > 0"),
            ));
        }
        for (i, n) in self.refine.iter().enumerate() {
            if TRAINED.contains(n) || self.refine[..i].contains(n) {
                return Err(Error::invalid(
                    ctx,
                    format!(
                        "refine lists {n} {}; list each expert landmark once",
                        if TRAINED.contains(n) {
                            "(a trained landmark)"
                        } else {
                            "twice"
                        }
                    ),
                ));
            }
        }
        if let Mirror::Only(names) = &self.mirror {
            let classified = self.classified();
            for (i, n) in names.iter().enumerate() {
                let why = if n.mirror() == *n {
                    "has no other side"
                } else if !classified.contains(n) {
                    "has no classifier (list the six trained landmarks or refined ones)"
                } else if names[..i].contains(n) {
                    "is listed twice"
                } else {
                    continue;
                };
                return Err(Error::invalid(
                    ctx,
                    format!("mirror lists {n}, which {why}; give true, false or sided classified landmarks"),
                ));
            }
        }
        if self.cluster_size == 0 {
            return Err(Error::invalid(ctx, "cluster_size = 0; give at least 1"));
        }
        {
            use crate::limits as l;
            let bound = |k: &str, v: usize, lo: u64, hi: u64| {
                l::count(k, v as u64, lo, hi).map_err(|m| Error::invalid(ctx, m))
            };
            bound("neighbours", self.neighbours, 0, l::TRAIN_NEIGHBOURS)?;
            bound("cluster_size", self.cluster_size, 1, l::CLUSTER_SIZE)?;
            bound("recentre", self.recentre, 0, l::RECENTRE)?;
            bound("cv_folds", self.cv_folds, 0, l::CV_FOLDS)?;
            bound(
                "hks_steps (entries)",
                self.hks_steps.len(),
                0,
                l::TRAIN_HKS_STEPS,
            )?;
            if let Some(&s) = self.hks_steps.iter().max() {
                bound("hks_steps", s, 0, l::TRAIN_HKS_STEPS - 1)?;
            }
            bound(
                "relief (rings)",
                self.relief.len(),
                0,
                l::TRAIN_RELIEF_RINGS,
            )?;
            if let Some(r) = self.relief.iter().find(|r| **r > l::TRAIN_RELIEF_RADIUS_MM) {
                return Err(Error::invalid(
                    ctx,
                    format!(
                        "relief lists the radius {r} mm; allowed up to {} mm",
                        l::TRAIN_RELIEF_RADIUS_MM
                    ),
                ));
            }
            if let Some(sp) = &self.shape {
                bound("shape.modes", sp.modes, 1, l::SHAPE_MODES)?;
                bound(
                    "shape.max_flagged",
                    sp.max_flagged,
                    0,
                    sp.landmarks.len() as u64,
                )?;
            }
        }
        if self.cv_folds == 1 {
            return Err(Error::invalid(
                ctx,
                "cv_folds = 1; give 0 (no cross-validation) or at least 2",
            ));
        }
        if self.control.len() < MIN_CONTROL {
            return Err(Error::invalid(
                ctx,
                format!(
                    "control lists {} landmarks; list at least {MIN_CONTROL}",
                    self.control.len()
                ),
            ));
        }
        if self.expert_offsets && self.control_source != ControlSource::Detected {
            return Err(Error::invalid(
                ctx,
                "expert_offsets = true needs the expert rules' landmarks of the training faces; \
                 set control_source = \"detected\"",
            ));
        }
        if !(self.tps_lambda >= 0.0 && self.tps_lambda.is_finite()) {
            return Err(Error::invalid(
                ctx,
                format!("tps_lambda = {}; give a finite value >= 0", self.tps_lambda),
            ));
        }
        if let Some(sp) = &self.shape {
            sp.validate()?;
        }
        if self.refined_seeds
            && (self.control_source != ControlSource::Detected || self.refine.is_empty())
        {
            return Err(Error::invalid(
                ctx,
                "refined_seeds = true needs the expert rules' landmarks of the training faces and classifiers to refine them; \
                 set control_source = \"detected\" and list landmarks in refine",
            ));
        }
        self.mlp.validate()?;
        self.adaboost.validate()?;
        Ok(())
    }

    fn band(&self, name: LandmarkName) -> Band {
        if let Some(b) = self.bands.get(&name) {
            return *b;
        }
        match name {
            LandmarkName::AlareRight | LandmarkName::AlareLeft => self.nostril,
            n if self.refine.contains(&n) => self.refine_band,
            _ => self.eye,
        }
    }

    /// The landmarks that get classifiers: the 6 [`TRAINED`], then `refine`.
    fn classified(&self) -> Vec<LandmarkName> {
        TRAINED.iter().chain(&self.refine).copied().collect()
    }

    fn trains(&self, c: ClassifierChoice) -> bool {
        self.train_both || self.classifier == c
    }
}

/// One training face: its mesh (canonical frame, mm, cleaned and smoothed),
/// features of that mesh, and ground-truth landmarks (control names and
/// any of the 6 [`TRAINED`] names).
#[derive(Debug, Clone, Copy)]
pub struct TrainingFace<'a> {
    /// A name for error messages.
    pub id: &'a str,
    /// The mesh.
    pub mesh: &'a Mesh,
    /// Its per-vertex features.
    pub features: &'a VertexFeatures,
    /// Its ground-truth landmarks.
    pub landmarks: &'a Landmarks,
    /// The landmarks the face's spline to the reference is fitted on
    /// (`None`: the ground truth); with [`ControlSource::Detected`], the
    /// expert rules' landmarks, as online.
    pub control: Option<&'a Landmarks>,
}

/// The classifiers of one landmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandmarkModel {
    /// The landmark.
    pub name: LandmarkName,
    /// Cluster seed: mean warped ground truth, reference space (mm).
    pub seed: [f64; 3],
    /// Training faces that had this landmark.
    pub faces: usize,
    /// Descriptor statistics of the training samples.
    pub standardiser: Standardiser,
    /// The MLP, when trained.
    pub mlp: Option<Classifier>,
    /// The AdaBoost ensemble, when trained.
    pub adaboost: Option<Classifier>,
}

/// A trained detector, as saved to a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainedModel {
    /// [`FORMAT_VERSION`] when written.
    pub format: u32,
    /// The settings it was trained with (online ones are the defaults of [`detect`]).
    pub params: TrainParams,
    /// The descriptor, entry by entry.
    pub layout: Vec<Feature>,
    /// Vertices of the reference mesh.
    pub reference_vertices: usize,
    /// The reference's control landmarks (mm) the seeds are relative to.
    pub reference_landmarks: Landmarks,
    /// One entry per [`TRAINED`] landmark, in that order.
    pub landmarks: Vec<LandmarkModel>,
    /// Offsets added to the expert landmarks online (`expert_offsets`;
    /// empty otherwise).
    #[serde(default)]
    pub expert_offsets: Vec<ExpertOffset>,
    /// One entry per `refine` landmark, in that order (their seeds are
    /// unused: their clusters surround the expert point).
    #[serde(default)]
    pub refined: Vec<LandmarkModel>,
    /// The shape model (`[train.shape]`; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeModel>,
    /// The expert rules' thresholds the model was trained on, when the
    /// rules shaped it (`control_source = "detected"`: its seeds, offsets
    /// and refinements are relative to the rules' landmarks); detection
    /// with the model uses them (`detect --model`), and a build whose
    /// recipe sets other thresholds is refused (absent for a model trained
    /// on true landmarks, and in older model files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expert: Option<super::expert::ExpertParams>,
}

/// The learnt offset of one expert landmark (`[train] expert_offsets`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertOffset {
    /// The landmark.
    pub name: LandmarkName,
    /// Per axis, the median of ground truth minus expert point over the
    /// training faces (mm, canonical frame).
    pub offset_mm: [f64; 3],
    /// Training faces that had both.
    pub faces: usize,
}

impl TrainedModel {
    /// Adds the learnt offsets to the expert landmarks in `landmarks`
    /// (those it has) and moves each to `snap` of the result (the closest
    /// surface point).
    pub fn apply_expert_offsets(
        &self,
        landmarks: &mut Landmarks,
        snap: impl Fn([f64; 3]) -> [f64; 3],
    ) {
        for o in &self.expert_offsets {
            if let Some(p) = landmarks.get(o.name) {
                landmarks.insert(o.name, snap(mesh::add(p, o.offset_mm)));
            }
        }
    }
}

/// The median offsets of the expert landmarks over `faces` (see
/// [`TrainParams::expert_offsets`]).
fn expert_offsets(faces: &[TrainingFace]) -> Result<Vec<ExpertOffset>> {
    if let Some(f) = faces.iter().find(|f| f.control.is_none()) {
        return Err(Error::invalid(
            format!("training face {}", f.id),
            "expert_offsets needs the expert rules' landmarks of every training face (its control); \
             set control_source = \"detected\"",
        ));
    }
    let mut out = Vec::new();
    for name in EXPERT {
        let d: Vec<[f64; 3]> = faces
            .iter()
            .filter_map(|f| Some(mesh::sub(f.landmarks.get(name)?, f.control?.get(name)?)))
            .filter(|d| d.iter().all(|v| v.is_finite()))
            .collect();
        if d.is_empty() {
            continue;
        }
        let mut offset_mm = [0.0; 3];
        for (k, o) in offset_mm.iter_mut().enumerate() {
            let mut axis: Vec<f64> = d.iter().map(|v| v[k]).collect();
            *o = crate::stats::median(&mut axis);
        }
        out.push(ExpertOffset {
            name,
            offset_mm,
            faces: d.len(),
        });
    }
    Ok(out)
}

/// Training facts of one landmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LandmarkReport {
    /// The landmark.
    pub name: LandmarkName,
    /// Faces with its ground truth.
    pub faces: usize,
    /// Positive samples before oversampling.
    pub positives: usize,
    /// Negative samples.
    pub negatives: usize,
    /// Root-mean-square distance (mm) of the warped ground truths from the seed.
    pub seed_spread_mm: f64,
    /// Cross-validation of the MLP.
    pub cv_mlp: Option<CvReport>,
    /// Cross-validation of AdaBoost.
    pub cv_adaboost: Option<CvReport>,
}

/// What [`train`] did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// Training faces.
    pub faces: usize,
    /// Whether hue and saturation are in the descriptor.
    pub colour: bool,
    /// Why colour is not used, when it is not.
    pub colour_note: Option<String>,
    /// Per landmark, in [`TRAINED`] order.
    pub landmarks: Vec<LandmarkReport>,
    /// The learnt expert-landmark offsets (as in the model; empty without
    /// `expert_offsets`).
    #[serde(default)]
    pub expert_offsets: Vec<ExpertOffset>,
    /// The shape model (as in the model; `None` without `[train.shape]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeModel>,
}

/// The descriptor layout for these settings and colour availability.
fn layout(params: &TrainParams, colour: bool) -> Vec<Feature> {
    let mut l = Vec::new();
    if colour {
        l.extend([Feature::Hue, Feature::Saturation]);
    }
    l.extend([
        Feature::K1,
        Feature::K2,
        Feature::Gaussian,
        Feature::ShapeIndex,
    ]);
    l.extend(params.hks_steps.iter().map(|&s| Feature::Hks(s)));
    l.extend((0..params.relief.len() * RELIEF_DIRECTIONS).map(Feature::Relief));
    if params.hole_distance {
        l.push(Feature::HoleDistance);
    }
    l
}

/// Checks that `f` holds every feature of `layout` for `n` vertices.
fn check_features(layout: &[Feature], f: &VertexFeatures, n: usize, ctx: &str) -> Result<()> {
    let lens = [
        f.k1.len(),
        f.k2.len(),
        f.gaussian.len(),
        f.shape_index.len(),
    ];
    if lens.iter().any(|&l| l != n) {
        return Err(Error::invalid(
            ctx,
            format!(
                "the features cover {} vertices but the mesh has {n}; compute the features on this mesh",
                f.k1.len()
            ),
        ));
    }
    if layout.contains(&Feature::Hue) {
        match &f.hsv {
            None => {
                return Err(Error::invalid(
                    ctx,
                    "the model's descriptor uses colour (hue, saturation) but this face has no vertex colours; \
                     use a model trained without colour (use_colour = false, or uncoloured training faces)",
                ))
            }
            Some(h) if h.len() != n => {
                return Err(Error::invalid(
                    ctx,
                    format!("{} colours for {n} vertices; compute the features on this mesh", h.len()),
                ))
            }
            _ => {}
        }
    }
    let steps: Vec<usize> = layout
        .iter()
        .filter_map(|x| match x {
            Feature::Hks(s) => Some(*s),
            _ => None,
        })
        .collect();
    if let Some(&max) = steps.iter().max() {
        match &f.hks {
            None => {
                return Err(Error::invalid(
                    ctx,
                    "the descriptor uses heat-kernel signatures but these features have none; \
                     compute them (compute_features with hks.eigenpairs > 0) or drop hks_steps",
                ))
            }
            Some(h) => {
                let missing = steps.iter().copied().find(|&s| h.slot(s).is_none());
                if max >= h.times.len() || missing.is_some() || h.values.len() != n * h.steps.len()
                {
                    return Err(Error::invalid(
                        ctx,
                        format!(
                            "the descriptor uses HKS step {} but the features hold {} of {} steps for {} vertices; \
                             compute more steps or lower hks_steps",
                            missing.unwrap_or(max),
                            h.steps.len(),
                            h.times.len(),
                            h.values.len() / h.steps.len().max(1)
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// One face as the classifiers read it: its mesh, its features, and what
/// is derived from the mesh on first use (the depth map of the relief
/// entries, the vertex-triangle incidence of the snaps), so that the
/// trained detector and the refinement of one face share them.
pub(crate) struct Source<'a> {
    features: &'a VertexFeatures,
    mesh: &'a Mesh,
    radii: &'a [f64],
    depth: OnceCell<DepthMap>,
    incident: OnceCell<VertexTriangles>,
    holes: OnceCell<Vec<[f64; 3]>>,
}

impl<'a> Source<'a> {
    fn new(radii: &'a [f64], mesh: &'a Mesh, features: &'a VertexFeatures) -> Source<'a> {
        Source {
            features,
            mesh,
            radii,
            depth: OnceCell::new(),
            incident: OnceCell::new(),
            holes: OnceCell::new(),
        }
    }

    /// The face `mesh` with `features`, read with `model`'s descriptor.
    pub(crate) fn of(
        model: &'a TrainedModel,
        mesh: &'a Mesh,
        features: &'a VertexFeatures,
    ) -> Source<'a> {
        Source::new(&model.params.relief, mesh, features)
    }

    fn incident(&self) -> &VertexTriangles {
        self.incident
            .get_or_init(|| VertexTriangles::new(self.mesh.n_vertices(), &self.mesh.triangles))
    }

    /// Appends vertex `v`'s descriptor to `out` (features checked
    /// beforehand). A relief offset off the surface reads as a drop of the
    /// ring's radius.
    fn descriptor(&self, layout: &[Feature], v: usize, out: &mut Vec<f64>) {
        let f = self.features;
        for x in layout {
            out.push(match x {
                Feature::Hue => f.hsv.as_ref().map_or(0.0, |h| h[v][0]),
                Feature::Saturation => f.hsv.as_ref().map_or(0.0, |h| h[v][1]),
                Feature::K1 => f.k1[v],
                Feature::K2 => f.k2[v],
                Feature::Gaussian => f.gaussian[v],
                Feature::ShapeIndex => f.shape_index[v],
                Feature::Hks(s) => f.hks.as_ref().map_or(0.0, |h| h.value(v, *s)),
                Feature::Relief(i) => {
                    let r = self
                        .radii
                        .get(i / RELIEF_DIRECTIONS)
                        .copied()
                        .unwrap_or(0.0);
                    let angle = std::f64::consts::TAU * (i % RELIEF_DIRECTIONS) as f64
                        / RELIEF_DIRECTIONS as f64;
                    let p = self.mesh.positions[v];
                    self.depth
                        .get_or_init(|| DepthMap::new(self.mesh, RELIEF_CELL_MM))
                        .height(p[0] + r * angle.cos(), p[2] + r * angle.sin())
                        .map_or(-r, |h| h - p[1])
                }
                Feature::HoleDistance => {
                    let p = self.mesh.positions[v];
                    self.holes
                        .get_or_init(|| {
                            hole_vertices(self.mesh.n_vertices(), &self.mesh.triangles)
                                .iter()
                                .map(|&h| self.mesh.positions[h as usize])
                                .collect()
                        })
                        .iter()
                        .map(|&q| mesh::dist(p, q))
                        .fold(HOLE_MAX_MM, f64::min)
                }
            });
        }
    }
}

/// The longer side of the bounding box: the thesis's "longer diameter of
/// the shape bounding box", read as the largest box side (not the diagonal).
fn diameter(m: &Mesh) -> f64 {
    m.bounds().map_or(0.0, |(lo, hi)| {
        (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max)
    })
}

/// The `k` vertices nearest `p` by (distance, index), nearest first.
fn nearest(positions: &[[f64; 3]], p: [f64; 3], k: usize) -> Vec<(f64, u32)> {
    let d: Vec<(f64, u32)> = positions
        .iter()
        .enumerate()
        .map(|(i, q)| (mesh::dist(p, *q), i as u32))
        .collect();
    super::first_k(d, k, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
}

/// The control names used for one face: `wanted` present on both sets.
fn control_names(wanted: &[LandmarkName], a: &Landmarks, b: &Landmarks) -> Vec<LandmarkName> {
    let mut v: Vec<LandmarkName> = wanted
        .iter()
        .copied()
        .filter(|n| a.get(*n).is_some() && b.get(*n).is_some())
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// The spline from `scan` landmarks to `reference` landmarks over `names`.
fn fit_warp(
    ctx: &str,
    names: &[LandmarkName],
    scan: &Landmarks,
    reference: &Landmarks,
    params: &TrainParams,
) -> Result<Tps> {
    if names.len() < MIN_CONTROL {
        let have: Vec<&str> = names.iter().map(|n| n.as_str()).collect();
        return Err(Error::invalid(
            ctx,
            format!(
                "{} control landmarks shared with the reference ({}); need at least {MIN_CONTROL} of {}",
                names.len(),
                if have.is_empty() { "none".to_string() } else { have.join(", ") },
                params
                    .control
                    .iter()
                    .map(|n| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let src: Vec<[f64; 3]> = names.iter().filter_map(|n| scan.get(*n)).collect();
    let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| reference.get(*n)).collect();
    if src.iter().chain(&dst).flatten().any(|v| !v.is_finite()) {
        return Err(Error::invalid(
            ctx,
            "a control landmark is not finite; check the landmark files",
        ));
    }
    Tps::fit(&src, &dst, None, params.tps_lambda, params.tps_poly)
        .map_err(|e| Error::invalid(ctx, e.to_string()))
}

/// One face's contribution: per trained landmark, the warped ground truth
/// and the positive and negative descriptors.
struct FaceSamples {
    mapped: Vec<Option<[f64; 3]>>,
    rows: Vec<(Samples, usize)>,
}

fn face_samples(
    face: &TrainingFace,
    reference_landmarks: &Landmarks,
    params: &TrainParams,
    layout: &[Feature],
) -> Result<FaceSamples> {
    let ctx = format!("training face {}", face.id);
    face.mesh.validate(&ctx)?;
    let n = face.mesh.n_vertices();
    if n == 0 {
        return Err(Error::invalid(&ctx, "the mesh has no vertices"));
    }
    check_features(layout, face.features, n, &ctx)?;
    let control = face.control.unwrap_or(face.landmarks);
    let names = control_names(&params.control, control, reference_landmarks);
    let tps = fit_warp(&ctx, &names, control, reference_landmarks, params)?;
    let diam = diameter(face.mesh);
    let names = params.classified();
    let mut mapped = Vec::with_capacity(names.len());
    let mut rows = Vec::with_capacity(names.len());
    let source = Source::new(&params.relief, face.mesh, face.features);
    for name in names {
        let mut s = Samples::new(layout.len());
        let Some(gt) = face.landmarks.get(name) else {
            mapped.push(None);
            rows.push((s, 0));
            continue;
        };
        let band = params.band(name);
        let band = (band.beta * diam, band.alpha * diam);
        let mut positives = landmark_samples(
            &ctx,
            &source,
            layout,
            name,
            gt,
            params.neighbours,
            band,
            false,
            &mut s,
        )?;
        mapped.push(Some(tps.apply(gt)));
        let partner = name.mirror();
        if params.mirror.covers(name) && partner != name {
            if let Some(other) = face.landmarks.get(partner) {
                positives += landmark_samples(
                    &ctx,
                    &source,
                    layout,
                    partner,
                    other,
                    params.neighbours,
                    band,
                    true,
                    &mut s,
                )?;
            }
        }
        rows.push((s, positives));
    }
    Ok(FaceSamples { mapped, rows })
}

/// Appends to `s` the samples of one ground-truth point `gt` of `name`:
/// positives at its nearest vertex and that vertex's `neighbours` nearest,
/// negatives at the vertices between `band.0` and `band.1` mm from it;
/// with `mirrored`, each descriptor as the mirror image of the face would
/// give it. Returns the number of positives.
#[allow(clippy::too_many_arguments)]
fn landmark_samples(
    ctx: &str,
    source: &Source,
    layout: &[Feature],
    name: LandmarkName,
    gt: [f64; 3],
    neighbours: usize,
    band: (f64, f64),
    mirrored: bool,
    s: &mut Samples,
) -> Result<usize> {
    if !gt.iter().all(|v| v.is_finite()) {
        return Err(Error::invalid(
            ctx,
            format!("ground truth {name} is not finite; check the landmark file"),
        ));
    }
    let pos = &source.mesh.positions;
    let gv = nearest(pos, gt, 1)[0].1 as usize;
    let positives = nearest(pos, pos[gv], neighbours + 1);
    let mut is_pos = vec![false; pos.len()];
    let mirror = mirrored.then(|| mirror_permutation(layout));
    let mut buf = Vec::with_capacity(layout.len());
    let mut reflected = Vec::with_capacity(layout.len());
    let mut push = |v: usize, label: bool, s: &mut Samples| {
        buf.clear();
        source.descriptor(layout, v, &mut buf);
        match &mirror {
            Some(perm) => {
                reflected.clear();
                reflected.extend(perm.iter().map(|&j| buf[j]));
                s.push(&reflected, label);
            }
            None => s.push(&buf, label),
        }
    };
    for &(_, v) in &positives {
        is_pos[v as usize] = true;
        push(v as usize, true, s);
    }
    for (v, p) in pos.iter().enumerate() {
        let d = mesh::dist(*p, gt);
        if d >= band.0 && d <= band.1 && !is_pos[v] {
            push(v, false, s);
        }
    }
    Ok(positives.len())
}

/// Where each entry of a descriptor reflected in x comes from: entry `i`
/// of the reflection is entry `perm[i]` of the original. Relief direction
/// k (angle 45 k degrees from +x toward +z) becomes direction 4 - k
/// (mod 8); every other entry is unchanged by a reflection.
fn mirror_permutation(layout: &[Feature]) -> Vec<usize> {
    layout
        .iter()
        .enumerate()
        .map(|(i, f)| match f {
            Feature::Relief(r) => {
                let (ring, k) = (r / RELIEF_DIRECTIONS, r % RELIEF_DIRECTIONS);
                let k2 = (RELIEF_DIRECTIONS + RELIEF_DIRECTIONS / 2 - k) % RELIEF_DIRECTIONS;
                let want = Feature::Relief(ring * RELIEF_DIRECTIONS + k2);
                layout.iter().position(|g| *g == want).unwrap_or(i)
            }
            _ => i,
        })
        .collect()
}

/// The mean of `mapped` (warped ground-truth points, not empty) and the
/// root-mean-square distance from it.
fn seed_of(mapped: &[[f64; 3]]) -> ([f64; 3], f64) {
    let mut seed = [0.0; 3];
    for p in mapped {
        seed = mesh::add(seed, *p);
    }
    seed = mesh::scale(seed, 1.0 / mapped.len() as f64);
    let spread = (mapped
        .iter()
        .map(|p| mesh::dist(*p, seed).powi(2))
        .sum::<f64>()
        / mapped.len() as f64)
        .sqrt();
    (seed, spread)
}

/// The control landmarks of training face `f` as online with
/// `refined_seeds`: its expert landmarks after `model`'s learnt offsets
/// and refinement.
fn refined_control(model: &TrainedModel, f: &TrainingFace) -> Result<Landmarks> {
    let mut c = f.control.unwrap_or(f.landmarks).clone();
    offsets_and_refine(model, &Source::of(model, f.mesh, f.features), &mut c, true)?;
    Ok(c)
}

/// Trains the detector on `faces` (see the module documentation).
///
/// Colour is used when `params.use_colour` is set and every face has
/// colours; otherwise hue and saturation leave the descriptor and the
/// report says why. Fails on invalid settings, a face with fewer than
/// [`MIN_CONTROL`] control landmarks shared with the reference, features
/// that do not match their mesh, a trained landmark no face has, or (with
/// cross-validation) fewer faces with a landmark than folds.
pub fn train(
    reference: &Mesh,
    reference_landmarks: &Landmarks,
    faces: &[TrainingFace],
    params: &TrainParams,
) -> Result<(TrainedModel, TrainReport)> {
    let ctx = "landmark training";
    params.validate()?;
    if faces.is_empty() {
        return Err(Error::invalid(ctx, "no training faces; give at least one"));
    }
    let all_coloured = faces.iter().all(|f| f.features.hsv.is_some());
    let colour = params.use_colour && all_coloured;
    let colour_note = if !params.use_colour {
        Some("use_colour = false".to_string())
    } else if !all_coloured {
        let n = faces.iter().filter(|f| f.features.hsv.is_none()).count();
        Some(format!(
            "{n} of {} training faces have no colours",
            faces.len()
        ))
    } else {
        None
    };
    let layout = layout(params, colour);
    let per_face: Vec<FaceSamples> = faces
        .par_iter()
        .map(|f| face_samples(f, reference_landmarks, params, &layout))
        .collect::<Result<_>>()?;
    let control_ref: Landmarks = Landmarks(
        reference_landmarks
            .0
            .iter()
            .filter(|(k, _)| params.control.contains(k))
            .map(|(k, v)| (*k, *v))
            .collect(),
    );
    let classified = params.classified();
    let mut models = Vec::with_capacity(classified.len());
    let mut reports = Vec::with_capacity(classified.len());
    let results: Vec<Result<(LandmarkModel, LandmarkReport)>> = classified
        .par_iter()
        .enumerate()
        .map(|(li, &name)| train_landmark(li, name, &per_face, params, layout.len()))
        .collect();
    for r in results {
        let (m, rep) = r?;
        models.push(m);
        reports.push(rep);
    }
    let refined = models.split_off(TRAINED.len());
    let offsets = if params.expert_offsets {
        expert_offsets(faces)?
    } else {
        Vec::new()
    };
    let shape = match &params.shape {
        Some(sp) => {
            let configurations: Vec<Vec<[f64; 3]>> = faces
                .iter()
                .filter_map(|f| sp.landmarks.iter().map(|n| f.landmarks.get(*n)).collect())
                .collect();
            Some(ShapeModel::fit(sp, &configurations)?)
        }
        None => None,
    };
    let mut model = TrainedModel {
        format: FORMAT_VERSION,
        params: params.clone(),
        layout,
        reference_vertices: reference.n_vertices(),
        reference_landmarks: control_ref,
        landmarks: models,
        expert_offsets: offsets.clone(),
        refined,
        shape: shape.clone(),
        expert: None,
    };
    if params.refined_seeds {
        // The seeds again, from splines on each face's refined control.
        let mapped: Vec<Vec<Option<[f64; 3]>>> = faces
            .par_iter()
            .map(|f| {
                let ctx = format!("training face {}", f.id);
                let c =
                    refined_control(&model, f).map_err(|e| Error::invalid(&ctx, e.to_string()))?;
                let names = control_names(&params.control, &c, reference_landmarks);
                let tps = fit_warp(&ctx, &names, &c, reference_landmarks, params)?;
                Ok(TRAINED
                    .iter()
                    .map(|n| f.landmarks.get(*n).map(|gt| tps.apply(gt)))
                    .collect())
            })
            .collect::<Result<_>>()?;
        for (li, (lm, rep)) in model
            .landmarks
            .iter_mut()
            .zip(reports.iter_mut())
            .enumerate()
        {
            let pts: Vec<[f64; 3]> = mapped.iter().filter_map(|m| m[li]).collect();
            let (seed, spread) = seed_of(&pts);
            lm.seed = seed;
            rep.seed_spread_mm = spread;
        }
    }
    Ok((
        model,
        TrainReport {
            faces: faces.len(),
            colour,
            colour_note,
            landmarks: reports,
            expert_offsets: offsets,
            shape,
        },
    ))
}

fn train_landmark(
    li: usize,
    name: LandmarkName,
    per_face: &[FaceSamples],
    params: &TrainParams,
    dim: usize,
) -> Result<(LandmarkModel, LandmarkReport)> {
    let ctx = format!("landmark training, {name}");
    let mapped: Vec<[f64; 3]> = per_face.iter().filter_map(|f| f.mapped[li]).collect();
    if mapped.is_empty() {
        return Err(Error::invalid(
            &ctx,
            format!("no training face has a ground-truth {name}; add it to the landmark files"),
        ));
    }
    let (seed, spread) = seed_of(&mapped);
    let mut data = Samples::new(dim);
    let mut groups = Vec::new();
    let mut positives = 0;
    for (fi, f) in per_face.iter().enumerate() {
        let (s, np) = &f.rows[li];
        data.x.extend_from_slice(&s.x);
        data.y.extend_from_slice(&s.y);
        groups.extend(std::iter::repeat_n(fi as u32, s.rows()));
        positives += np;
    }
    data.validate_two_classes(&ctx).map_err(|e| {
        Error::invalid(
            &ctx,
            format!("{e}; widen the negative band (alpha, beta) or use denser meshes"),
        )
    })?;
    let standardiser = Standardiser::fit(&data)?;
    let balanced = learn::balance(&standardiser.apply(&data));
    let specs = [
        (
            ClassifierChoice::Mlp,
            ClassifierSpec::Mlp(params.mlp.clone()),
        ),
        (
            ClassifierChoice::Adaboost,
            ClassifierSpec::Adaboost(params.adaboost.clone()),
        ),
    ];
    let mut fitted: [Option<Classifier>; 2] = [None, None];
    let mut cv: [Option<CvReport>; 2] = [None, None];
    for (k, (choice, spec)) in specs.iter().enumerate() {
        if !params.trains(*choice) {
            continue;
        }
        let stream = (li * 2 + k) as u64;
        fitted[k] = Some(Classifier::fit(
            spec,
            &balanced,
            learn::mix_seed(params.seed, 100 + stream),
        )?);
        if params.cv_folds >= 2 {
            let opts = CvOptions {
                folds: params.cv_folds,
                seed: learn::mix_seed(params.seed, 200 + stream),
                standardise: true,
                balance: true,
            };
            cv[k] = Some(
                learn::cross_validate(spec, &data, Some(&groups), &opts)
                    .map_err(|e| Error::invalid(&ctx, format!("{e} (or set cv_folds = 0)")))?,
            );
        }
    }
    let [mlp, adaboost] = fitted;
    let [cv_mlp, cv_adaboost] = cv;
    Ok((
        LandmarkModel {
            name,
            seed,
            faces: mapped.len(),
            standardiser,
            mlp,
            adaboost,
        },
        LandmarkReport {
            name,
            faces: mapped.len(),
            positives,
            negatives: data.rows() - positives,
            seed_spread_mm: spread,
            cv_mlp,
            cv_adaboost,
        },
    ))
}

impl TrainedModel {
    /// The model file's bytes: pretty JSON, fields in declaration order and
    /// floats in shortest round-trip form, so equal models give equal bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut b = serde_json::to_vec_pretty(self)
            .map_err(|e| Error::invalid("trained landmark model", e.to_string()))?;
        b.push(b'\n');
        Ok(b)
    }

    /// Reads a model from [`to_bytes`](Self::to_bytes) output; `path` names
    /// the source in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<TrainedModel> {
        let m: TrainedModel = serde_json::from_slice(bytes).map_err(|e| {
            Error::format(
                path,
                Location::Line(e.line()),
                "a trained landmark model (JSON written by TrainedModel::save)",
                e.to_string(),
                "retrain the model or check the file",
            )
        })?;
        if m.format != FORMAT_VERSION {
            return Err(Error::format(
                path,
                Location::Key("format".into()),
                format!("model format {FORMAT_VERSION}"),
                format!("format {}", m.format),
                "retrain the model with this version",
            ));
        }
        m.check().map_err(|(field, e)| {
            Error::format(
                path,
                Location::Key(field),
                "a consistent trained landmark model",
                e,
                "retrain the model with `build-corpus train`",
            )
        })?;
        Ok(m)
    }

    /// Writes the model atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, &self.to_bytes()?)
    }

    /// Reads a model written by [`save`](Self::save).
    pub fn load(path: &Path) -> Result<TrainedModel> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes, path)
    }

    /// BLAKE3 of the model file's bytes, hex.
    pub fn hash(&self) -> Result<String> {
        Ok(blake3::hash(&self.to_bytes()?).to_hex().to_string())
    }

    /// Checks that the parts fit together; the error names the field.
    /// See [`check`](Self::check).
    pub fn validate(&self) -> Result<()> {
        self.check().map_err(|(field, m)| {
            Error::invalid("trained landmark model", format!("{field}: {m}"))
        })?;
        if let Some(e) = &self.expert {
            e.validate()
                .map_err(|m| Error::invalid("trained landmark model", format!("expert: {m}")))?;
        }
        Ok(())
    }

    /// Checks every part of a model against its settings, as a file may
    /// hold anything: the settings' own ranges, every trained landmark once
    /// and in order, a descriptor layout that the settings produce, finite
    /// seeds and statistics of the descriptor's length, the online
    /// classifier present, every classifier of the kind and shape its
    /// settings train (an MLP `dim -> hidden... -> 1` with finite weights,
    /// AdaBoost stumps on existing features), finite reference landmarks
    /// and offsets, and the shape model. Returns the field (a dotted path
    /// such as `landmarks[2].mlp.layers[0].w`) and what is wrong.
    pub fn check(&self) -> std::result::Result<(), (String, String)> {
        let retrain = "; retrain the model";
        self.params
            .validate()
            .map_err(|e| ("params".to_string(), e.to_string()))?;
        let names: Vec<LandmarkName> = self.landmarks.iter().map(|l| l.name).collect();
        if names != TRAINED {
            return Err((
                "landmarks".into(),
                format!("holds landmarks {names:?}; expected {TRAINED:?}{retrain}"),
            ));
        }
        let refined: Vec<LandmarkName> = self.refined.iter().map(|l| l.name).collect();
        if refined != self.params.refine {
            return Err((
                "refined".into(),
                format!(
                    "holds refined landmarks {refined:?}; its settings list {:?}{retrain}",
                    self.params.refine
                ),
            ));
        }
        if self.shape.as_ref().map(|m| &m.params) != self.params.shape.as_ref() {
            return Err((
                "shape".into(),
                format!("its shape model does not match its [train.shape] settings{retrain}"),
            ));
        }
        if let Some(m) = &self.shape {
            m.validate()
                .map_err(|e| ("shape".to_string(), e.to_string()))?;
        }
        let colour = self.layout.contains(&Feature::Hue);
        let expected = layout(&self.params, colour);
        if self.layout != expected {
            return Err((
                "layout".into(),
                format!(
                    "the descriptor {:?} is not the one its settings (hks_steps, relief, hole_distance, colour) give, {expected:?}{retrain}",
                    self.layout
                ),
            ));
        }
        crate::limits::count(
            "reference_vertices",
            self.reference_vertices as u64,
            1,
            crate::limits::READ_MAX_VERTICES,
        )
        .map_err(|m| ("reference_vertices".to_string(), m))?;
        if let Some((n, p)) = self
            .reference_landmarks
            .0
            .iter()
            .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
        {
            return Err((
                format!("reference_landmarks.{n}"),
                format!("{p:?} is not finite"),
            ));
        }
        for (k, o) in self.expert_offsets.iter().enumerate() {
            if !o.offset_mm.iter().all(|c| c.is_finite() && c.abs() <= 1e3) {
                return Err((
                    format!("expert_offsets[{k}].offset_mm"),
                    format!("{:?}; offsets must be finite and within 1 m", o.offset_mm),
                ));
            }
        }
        let d = self.layout.len();
        let specs = [
            (
                ClassifierChoice::Mlp,
                ClassifierSpec::Mlp(self.params.mlp.clone()),
            ),
            (
                ClassifierChoice::Adaboost,
                ClassifierSpec::Adaboost(self.params.adaboost.clone()),
            ),
        ];
        let all = self
            .landmarks
            .iter()
            .enumerate()
            .map(|(k, l)| (format!("landmarks[{k}]"), l))
            .chain(
                self.refined
                    .iter()
                    .enumerate()
                    .map(|(k, l)| (format!("refined[{k}]"), l)),
            );
        for (at, l) in all {
            let name = l.name;
            // A part's message is `sub.field: what is wrong`.
            let part = |prefix: String, e: String| {
                let (sub, what) = e.split_once(": ").unwrap_or(("", e.as_str()));
                let field = if sub.is_empty() {
                    prefix
                } else {
                    format!("{prefix}.{sub}")
                };
                (field, format!("({name}) {what}{retrain}"))
            };
            if !l.seed.iter().all(|v| v.is_finite()) {
                return Err(part(
                    format!("{at}.seed"),
                    format!(": {:?} is not finite", l.seed),
                ));
            }
            l.standardiser
                .check(d)
                .map_err(|e| part(format!("{at}.standardiser"), e))?;
            for ((choice, spec), (field, c)) in specs
                .iter()
                .zip([("mlp", &l.mlp), ("adaboost", &l.adaboost)])
            {
                match c {
                    Some(c) => c
                        .check(d, spec)
                        .map_err(|e| part(format!("{at}.{field}"), e))?,
                    None if *choice == self.params.classifier => {
                        return Err(part(
                            format!("{at}.{field}"),
                            format!(
                                ": missing; the model detects with classifier = {:?}",
                                self.params.classifier
                            ),
                        ))
                    }
                    None => {}
                }
            }
        }
        Ok(())
    }
}

/// The surface of the triangles with a vertex in `cluster`, for snapping
/// the cluster's weighted centre (a convex combination of its vertices)
/// without indexing the whole scan; `None` when no triangle touches it.
/// The triangles are taken in index order, through the vertex-triangle
/// incidence `incident`.
fn local_surface(
    m: &Mesh,
    incident: &VertexTriangles,
    cluster: &[(f64, u32)],
) -> Option<Result<SurfaceIndex>> {
    let mut ids: Vec<u32> = cluster
        .iter()
        .flat_map(|&(_, v)| incident.of(v))
        .copied()
        .collect();
    if ids.is_empty() {
        return None;
    }
    ids.sort_unstable();
    ids.dedup();
    let mut remap: HashMap<u32, u32> = HashMap::new();
    let mut positions = Vec::new();
    let triangles = ids
        .iter()
        .map(|&t| {
            m.triangles[t as usize].map(|v| {
                *remap.entry(v).or_insert_with(|| {
                    positions.push(m.positions[v as usize]);
                    (positions.len() - 1) as u32
                })
            })
        })
        .collect();
    Some(SurfaceIndex::new(&Mesh::new(positions, triangles)))
}

/// One detected landmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectedLandmark {
    /// The landmark.
    pub name: LandmarkName,
    /// Its position on the scan (mm, scan coordinates).
    pub position: [f64; 3],
    /// The cluster vertex picked (max probability) or nearest the
    /// snapped centre (weighted centre).
    pub vertex: u32,
    /// The classifier's probability at `vertex`.
    pub probability: f64,
    /// The highest probability in the cluster.
    pub cluster_max: f64,
    /// Cluster vertices classified as landmark (probability >= 0.5).
    pub positives: usize,
}

/// What [`detect`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The 6 landmarks (mm, scan coordinates).
    pub landmarks: Landmarks,
    /// Details, in [`TRAINED`] order.
    pub details: Vec<DetectedLandmark>,
    /// The control landmarks the spline used.
    pub control: Vec<LandmarkName>,
}

/// Online settings; [`DetectOptions::of`] gives the model's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DetectOptions {
    /// How a cluster's point is picked.
    pub pick: Pick,
    /// Which classifier scores the clusters (the model must hold it).
    pub classifier: ClassifierChoice,
    /// Scan vertices per cluster.
    pub cluster_size: usize,
    /// Passes after the first, each on a cluster around the last pick.
    pub recentre: usize,
}

impl DetectOptions {
    /// The settings the model was trained with.
    pub fn of(model: &TrainedModel) -> Self {
        DetectOptions {
            pick: model.params.pick,
            classifier: model.params.classifier,
            cluster_size: model.params.cluster_size,
            recentre: model.params.recentre,
        }
    }
}

/// Detects the 6 [`TRAINED`] landmarks on `mesh` with the model's online
/// settings (see [`detect_with`]).
pub fn detect(
    model: &TrainedModel,
    reference_landmarks: &Landmarks,
    mesh: &Mesh,
    features: &VertexFeatures,
    control: &Landmarks,
) -> Result<Detection> {
    detect_with(
        model,
        reference_landmarks,
        mesh,
        features,
        control,
        &DetectOptions::of(model),
    )
}

/// Detects the 6 landmarks on `mesh` (canonical frame, mm, cleaned and
/// smoothed as in training) whose `features` were computed on it, with the
/// scan's `control` landmarks (e.g. the expert rules' 10). Fails when the
/// face lacks a feature the model needs (colour, HKS), fewer than
/// [`MIN_CONTROL`] control landmarks are shared with the reference, the
/// reference landmarks are not the model's, or the model lacks the chosen
/// classifier.
pub fn detect_with(
    model: &TrainedModel,
    reference_landmarks: &Landmarks,
    mesh: &Mesh,
    features: &VertexFeatures,
    control: &Landmarks,
    opts: &DetectOptions,
) -> Result<Detection> {
    detect_in(
        model,
        reference_landmarks,
        &Source::of(model, mesh, features),
        control,
        opts,
    )
}

/// Checks what detection and refinement need of the model, the face and
/// the options; `ctx` names the step in the message.
fn check_inputs(
    model: &TrainedModel,
    source: &Source,
    opts: &DetectOptions,
    ctx: &str,
) -> Result<()> {
    model.validate()?;
    let mesh = source.mesh;
    mesh.validate(ctx)?;
    if mesh.n_vertices() == 0 || opts.cluster_size == 0 {
        return Err(Error::invalid(
            ctx,
            "an empty mesh or cluster_size = 0; give a mesh with vertices and cluster_size >= 1",
        ));
    }
    check_features(&model.layout, source.features, mesh.n_vertices(), ctx)
}

/// [`detect_with`] on a face whose [`Source`] the caller keeps (to refine
/// with it afterwards).
pub(crate) fn detect_in(
    model: &TrainedModel,
    reference_landmarks: &Landmarks,
    source: &Source,
    control: &Landmarks,
    opts: &DetectOptions,
) -> Result<Detection> {
    let ctx = "trained landmark detection";
    check_inputs(model, source, opts, ctx)?;
    let mesh = source.mesh;
    for (name, p) in &model.reference_landmarks.0 {
        match reference_landmarks.get(*name) {
            Some(q) if mesh::dist(*p, q) <= 1e-6 => {}
            _ => {
                return Err(Error::invalid(
                    ctx,
                    format!(
                        "reference landmark {name} is missing or differs from the one the model was trained with; \
                         detect with the model's reference"
                    ),
                ))
            }
        }
    }
    let names = control_names(&model.params.control, control, &model.reference_landmarks);
    let tps = fit_warp(
        ctx,
        &names,
        control,
        &model.reference_landmarks,
        &model.params,
    )?;
    let mapped: Vec<[f64; 3]> = mesh.positions.par_iter().map(|&p| tps.apply(p)).collect();
    let mut out = Landmarks::new();
    let mut details = Vec::with_capacity(TRAINED.len());
    for lm in &model.landmarks {
        let cluster = nearest(&mapped, lm.seed, opts.cluster_size);
        let d = locate(model, lm, source, &cluster, opts)?;
        out.insert(lm.name, d.position);
        details.push(d);
    }
    Ok(Detection {
        landmarks: out,
        details,
        control: names,
    })
}

/// Scores `cluster` (distance, vertex) with landmark model `lm`'s classifier
/// and picks one point (see [`Pick`]).
fn score_cluster(
    model: &TrainedModel,
    lm: &LandmarkModel,
    source: &Source,
    cluster: &[(f64, u32)],
    opts: &DetectOptions,
    memo: &mut HashMap<u32, f64>,
) -> Result<DetectedLandmark> {
    let ctx = "trained landmark detection";
    let mesh = source.mesh;
    let clf = match opts.classifier {
        ClassifierChoice::Mlp => lm.mlp.as_ref(),
        ClassifierChoice::Adaboost => lm.adaboost.as_ref(),
    }
    .ok_or_else(|| {
        Error::invalid(
            ctx,
            format!(
                "the model holds no {:?} classifier for {}; train with train_both = true or that classifier",
                opts.classifier, lm.name
            ),
        )
    })?;
    let mut row = Vec::with_capacity(model.layout.len());
    let probs: Vec<f64> = cluster
        .iter()
        .map(|&(_, v)| {
            *memo.entry(v).or_insert_with(|| {
                row.clear();
                source.descriptor(&model.layout, v as usize, &mut row);
                lm.standardiser.apply_in_place(&mut row);
                clf.predict_proba(&row)
            })
        })
        .collect();
    if probs.iter().any(|p| !p.is_finite()) {
        return Err(Error::invalid(
            ctx,
            format!(
                "a descriptor near {} is not finite; check the features",
                lm.name
            ),
        ));
    }
    let mut best = 0;
    for (i, p) in probs.iter().enumerate() {
        if *p > probs[best] {
            best = i;
        }
    }
    let positives = probs.iter().filter(|&&p| p >= 0.5).count();
    let (position, vertex) = match opts.pick {
        Pick::MaxProbability => {
            let v = cluster[best].1;
            (mesh.positions[v as usize], v)
        }
        Pick::WeightedCentre => {
            let use_all = positives == 0;
            let (mut c, mut wsum) = ([0.0; 3], 0.0);
            for (&(_, v), &p) in cluster.iter().zip(&probs) {
                if use_all || p >= 0.5 {
                    c = mesh::add(c, mesh::scale(mesh.positions[v as usize], p));
                    wsum += p;
                }
            }
            if wsum > 0.0 {
                let centre = mesh::scale(c, 1.0 / wsum);
                let nearest_vertex = |p: [f64; 3]| {
                    cluster
                        .iter()
                        .map(|&(_, v)| v)
                        .min_by(|&a, &b| {
                            mesh::dist(mesh.positions[a as usize], p)
                                .total_cmp(&mesh::dist(mesh.positions[b as usize], p))
                        })
                        .unwrap_or(cluster[best].1)
                };
                match local_surface(mesh, source.incident(), cluster) {
                    Some(ix) => {
                        let hit = ix?.closest(centre).point;
                        (hit, nearest_vertex(hit))
                    }
                    None => {
                        let v = nearest_vertex(centre);
                        (mesh.positions[v as usize], v)
                    }
                }
            } else {
                let v = cluster[best].1;
                (mesh.positions[v as usize], v)
            }
        }
    };
    let probability = cluster
        .iter()
        .position(|&(_, v)| v == vertex)
        .map_or(probs[best], |i| probs[i]);
    Ok(DetectedLandmark {
        name: lm.name,
        position,
        vertex,
        probability,
        cluster_max: probs[best],
        positives,
    })
}

/// Scores `cluster` with landmark model `lm`'s classifier and picks a
/// point, then makes `opts.recentre` more passes, each on the
/// `cluster_size` scan vertices nearest the last pick. Each vertex is
/// scored once (the passes' clusters overlap).
fn locate(
    model: &TrainedModel,
    lm: &LandmarkModel,
    source: &Source,
    cluster: &[(f64, u32)],
    opts: &DetectOptions,
) -> Result<DetectedLandmark> {
    let mut memo = HashMap::new();
    let mut d = score_cluster(model, lm, source, cluster, opts, &mut memo)?;
    for _ in 0..opts.recentre {
        let cluster = nearest(&source.mesh.positions, d.position, opts.cluster_size);
        d = score_cluster(model, lm, source, &cluster, opts, &mut memo)?;
    }
    Ok(d)
}

/// Refines the model's `refine` landmarks of `landmarks` (the expert
/// rules' points on `mesh`, after any learnt offsets): each is replaced by
/// the point its classifier picks among the `cluster_size` scan vertices
/// nearest it. A landmark `landmarks` lacks is left out. Fails as
/// [`detect_with`] does on features the model needs.
pub fn refine(
    model: &TrainedModel,
    mesh: &Mesh,
    features: &VertexFeatures,
    landmarks: &Landmarks,
    opts: &DetectOptions,
) -> Result<Vec<DetectedLandmark>> {
    refine_in(model, &Source::of(model, mesh, features), landmarks, opts)
}

/// [`refine`] on a face whose [`Source`] the caller keeps.
pub(crate) fn refine_in(
    model: &TrainedModel,
    source: &Source,
    landmarks: &Landmarks,
    opts: &DetectOptions,
) -> Result<Vec<DetectedLandmark>> {
    if model.refined.is_empty() {
        return Ok(Vec::new());
    }
    check_inputs(model, source, opts, "refining expert landmarks")?;
    let mut out = Vec::with_capacity(model.refined.len());
    for lm in &model.refined {
        let Some(p) = landmarks.get(lm.name) else {
            continue;
        };
        let cluster = nearest(&source.mesh.positions, p, opts.cluster_size);
        out.push(locate(model, lm, source, &cluster, opts)?);
    }
    Ok(out)
}

/// Adds the model's learnt offsets to the expert landmarks in `landmarks`
/// (each snapped to the surface), then, with `refine`, moves the refined
/// ones to their classifiers' picks; returns those picks. Online and in
/// training with `refined_seeds` alike.
pub(crate) fn offsets_and_refine(
    model: &TrainedModel,
    source: &Source,
    landmarks: &mut Landmarks,
    refine: bool,
) -> Result<Vec<DetectedLandmark>> {
    if !model.expert_offsets.is_empty() {
        let surface = crate::geometry::spatial::SurfaceScan::new(source.mesh);
        model.apply_expert_offsets(landmarks, |p| surface.snap(p));
    }
    if !refine {
        return Ok(Vec::new());
    }
    let picks = refine_in(model, source, landmarks, &DetectOptions::of(model))?;
    for d in &picks {
        landmarks.insert(d.name, d.position);
    }
    Ok(picks)
}

/// Detects landmark `name` again around `around` (scan coordinates, for
/// example where the shape model predicts it): its classifier, trained or
/// refined, scores the `cluster_size` scan vertices nearest that point,
/// with the recentring passes. `None` when the model has no classifier for
/// `name`.
pub(crate) fn redetect_in(
    model: &TrainedModel,
    source: &Source,
    name: LandmarkName,
    around: [f64; 3],
    opts: &DetectOptions,
) -> Result<Option<DetectedLandmark>> {
    let Some(lm) = model
        .landmarks
        .iter()
        .chain(&model.refined)
        .find(|l| l.name == name)
    else {
        return Ok(None);
    };
    check_inputs(model, source, opts, "detecting a flagged landmark again")?;
    let cluster = nearest(&source.mesh.positions, around, opts.cluster_size);
    Ok(Some(locate(model, lm, source, &cluster, opts)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::features::local_features;
    use crate::geometry::primitives;

    /// The mirrored descriptor of the plane y = 0.3 x - 0.2 z is the
    /// descriptor of its mirror image y = -0.3 x - 0.2 z, entry by entry.
    #[test]
    fn a_mirrored_descriptor_is_the_descriptor_of_the_mirror_image() {
        let params = TrainParams {
            relief: vec![2.0, 5.0],
            hks_steps: Vec::new(),
            ..TrainParams::default()
        };
        let layout = layout(&params, false);
        let centre_of = |m: &Mesh| {
            m.positions
                .iter()
                .position(|p| p[0].abs() < 1e-9 && p[2].abs() < 1e-9)
                .unwrap()
        };
        let read = |slope: f64| {
            let plane = primitives::height_field(41, 41, 20.0, |x, z| slope * x - 0.2 * z);
            let features = local_features(&plane, &Default::default()).unwrap();
            let source = Source::new(&params.relief, &plane, &features);
            let mut out = Vec::new();
            source.descriptor(&layout, centre_of(&plane), &mut out);
            out
        };
        let original = read(0.3);
        let mirrored: Vec<f64> = mirror_permutation(&layout)
            .iter()
            .map(|&j| original[j])
            .collect();
        let image = read(-0.3);
        assert_eq!(mirrored.len(), image.len());
        for (i, (a, b)) in mirrored.iter().zip(&image).enumerate() {
            assert!(
                (a - b).abs() < 1e-9,
                "entry {i} ({:?}): {a} vs {b}",
                layout[i]
            );
        }
        // And the relief did change: the plane is not its own mirror image.
        assert!(read(0.3)
            .iter()
            .zip(&image)
            .any(|(a, b)| (a - b).abs() > 0.1));
    }

    /// `mirror` reads as a bool or a list; a list mirrors only its sided,
    /// classified landmarks, and anything else is an error naming it.
    #[test]
    fn mirror_is_every_sided_landmark_or_a_list() {
        let read = |toml_text: &str| -> TrainParams { toml::from_str(toml_text).unwrap() };
        assert!(TrainParams::default().mirror.is_off());
        let every = read("mirror = true");
        assert!(every.mirror.covers(LandmarkName::CheilionLeft));
        assert!(!every.mirror.covers(LandmarkName::Nasion));
        let some = read("mirror = [\"alare_right\", \"alare_left\"]");
        assert_eq!(
            some.mirror,
            Mirror::Only(vec![LandmarkName::AlareRight, LandmarkName::AlareLeft])
        );
        some.validate().unwrap();
        assert!(some.mirror.covers(LandmarkName::AlareLeft));
        assert!(!some.mirror.covers(LandmarkName::EndocanthionLeft));
        for (list, named) in [
            ("[\"nasion\"]", "nasion, which has no other side"),
            (
                "[\"cheilion_right\"]",
                "cheilion_right, which has no classifier",
            ),
            (
                "[\"alare_left\", \"alare_left\"]",
                "alare_left, which is listed twice",
            ),
        ] {
            let e = read(&format!("mirror = {list}")).validate().unwrap_err();
            assert!(e.to_string().contains(named), "{e}");
        }
        // Off, the key is not written (model files stay as they were); an
        // empty list is off but round-trips as itself.
        let json = serde_json::to_string(&TrainParams::default()).unwrap();
        assert!(!json.contains("mirror"), "{json}");
        let empty = read("mirror = []");
        assert!(empty.mirror.is_off());
        let back: TrainParams =
            serde_json::from_str(&serde_json::to_string(&empty).unwrap()).unwrap();
        assert_eq!(back, empty);
    }

    /// On a flat 40 mm square with 1 mm spacing and the squares inside
    /// |x|, |z| < 3 mm cut out, the hole distance is the exact distance to
    /// the hole's square rim, capped at [`HOLE_MAX_MM`]; the outer border
    /// does not count, and without the hole every vertex reads the cap.
    #[test]
    fn hole_distance_is_the_distance_to_the_rim_of_the_hole_only() {
        let params = TrainParams {
            hole_distance: true,
            hks_steps: Vec::new(),
            ..TrainParams::default()
        };
        let layout = layout(&params, false);
        assert_eq!(layout.last(), Some(&Feature::HoleDistance));
        let plane = primitives::height_field(41, 41, 20.0, |_, _| 0.0);
        let inside = |t: &[u32; 3]| {
            t.iter().all(|&v| {
                let p = plane.positions[v as usize];
                p[0].abs() <= 3.0 + 1e-9 && p[2].abs() <= 3.0 + 1e-9
            })
        };
        let holed = Mesh::new(
            plane.positions.clone(),
            plane
                .triangles
                .iter()
                .filter(|t| !inside(t))
                .copied()
                .collect(),
        );
        let at = |m: &Mesh, x: f64, z: f64| {
            m.positions
                .iter()
                .position(|p| (p[0] - x).abs() < 1e-9 && (p[2] - z).abs() < 1e-9)
                .unwrap()
        };
        let read = |m: &Mesh, x: f64, z: f64| {
            let features = local_features(m, &Default::default()).unwrap();
            let source = Source::new(&params.relief, m, &features);
            let mut out = Vec::new();
            source.descriptor(&layout, at(m, x, z), &mut out);
            *out.last().unwrap()
        };
        for (x, z, want) in [
            (3.0, 0.0, 0.0),
            (-3.0, 2.0, 0.0),
            (8.0, 0.0, 5.0),
            (0.0, -12.0, 9.0),
            (6.0, 7.0, 5.0),
            (15.0, 15.0, HOLE_MAX_MM),
            (20.0, 0.0, HOLE_MAX_MM),
        ] {
            let got = read(&holed, x, z);
            assert!((got - want).abs() < 1e-9, "({x}, {z}): {got} vs {want}");
        }
        assert_eq!(read(&plane, 8.0, 0.0), HOLE_MAX_MM);
        assert_eq!(read(&plane, 20.0, 0.0), HOLE_MAX_MM);
    }

    /// On the plane y = 0.3 x - 0.2 z the relief at radius r in direction
    /// k is exactly 0.3 r cos(45 k) - 0.2 r sin(45 k); off the plane it
    /// reads as a drop of r.
    #[test]
    fn relief_of_a_tilted_plane_is_its_slope_times_the_offset() {
        let plane = primitives::height_field(41, 41, 20.0, |x, z| 0.3 * x - 0.2 * z);
        let features = local_features(&plane, &Default::default()).unwrap();
        let params = TrainParams {
            relief: vec![2.0, 5.0],
            ..TrainParams::default()
        };
        let layout = layout(&params, false);
        let source = Source::new(&params.relief, &plane, &features);
        let centre = plane
            .positions
            .iter()
            .position(|p| p[0].abs() < 1e-9 && p[2].abs() < 1e-9)
            .unwrap();
        let mut out = Vec::new();
        source.descriptor(&layout, centre, &mut out);
        let first = layout
            .iter()
            .position(|f| *f == Feature::Relief(0))
            .unwrap();
        assert_eq!(out.len() - first, 2 * RELIEF_DIRECTIONS);
        for (i, got) in out[first..].iter().enumerate() {
            let r = params.relief[i / RELIEF_DIRECTIONS];
            let a = std::f64::consts::TAU * (i % RELIEF_DIRECTIONS) as f64 / 8.0;
            let want = 0.3 * r * a.cos() - 0.2 * r * a.sin();
            assert!((got - want).abs() < 1e-9, "entry {i}: {got} vs {want}");
        }
        // A corner vertex: the offsets outside the plane read -r.
        let corner = plane
            .positions
            .iter()
            .position(|p| p[0] > 19.9 && p[2] > 19.9)
            .unwrap();
        out.clear();
        source.descriptor(&layout, corner, &mut out);
        // Direction 1 (45 degrees, toward +x and +z) leaves the plane.
        assert_eq!(out[first + 1], -2.0);
        assert_eq!(out[first + RELIEF_DIRECTIONS + 1], -5.0);
    }
}
