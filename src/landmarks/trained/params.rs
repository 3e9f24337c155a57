//! The detector's settings: `[train]` of a recipe ([`TrainParams`]), the
//! descriptor's parts ([`Feature`]), the classifier, the control
//! landmarks' source, the pick and the mirrored samples, with their
//! validation.

use crate::error::{Error, Result};
use crate::geometry::tps::PolyPart;
use crate::landmarks::shape::ShapeParams;
use crate::landmarks::LandmarkName;
use crate::learn::{AdaBoostParams, MlpParams};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// [`hole_vertices`](crate::geometry::topology::hole_vertices)), at most [`HOLE_MAX_MM`](super::HOLE_MAX_MM): the eye
    /// corners and the corners of an open mouth lie at the ends of holes.
    HoleDistance,
}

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
    /// [`crate::landmarks::shape`]; `None`, the default: no check, the thesis).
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
        self.check_lists(ctx)?;
        self.check_counts(ctx)?;
        if self.cv_folds == 1 {
            return Err(Error::setting(
                ctx,
                "cv_folds = 1; give 0 (no cross-validation) or at least 2",
            ));
        }
        if self.control.len() < MIN_CONTROL {
            return Err(Error::setting(
                ctx,
                format!(
                    "control lists {} landmarks; list at least {MIN_CONTROL}",
                    self.control.len()
                ),
            ));
        }
        if self.expert_offsets && self.control_source != ControlSource::Detected {
            return Err(Error::setting(
                ctx,
                "expert_offsets = true needs the expert rules' landmarks of the training faces; \
                 set control_source = \"detected\"",
            ));
        }
        if !(self.tps_lambda >= 0.0 && self.tps_lambda.is_finite()) {
            return Err(Error::setting(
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
            return Err(Error::setting(
                ctx,
                "refined_seeds = true needs the expert rules' landmarks of the training faces and classifiers to refine them; \
                 set control_source = \"detected\" and list landmarks in refine",
            ));
        }
        self.mlp.validate()?;
        self.adaboost.validate()?;
        Ok(())
    }

    /// Checks the negative bands, relief radii, refined landmarks and
    /// mirrored landmarks.
    fn check_lists(&self, ctx: &str) -> Result<()> {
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
                return Err(Error::setting(
                    ctx,
                    format!(
                        "{name}: alpha = {}, beta = {}; need 0 <= beta < alpha (fractions of the face diameter)",
                        b.alpha, b.beta
                    ),
                ));
            }
        }
        if let Some(r) = self.relief.iter().find(|r| !(**r > 0.0 && r.is_finite())) {
            return Err(Error::setting(
                ctx,
                format!("relief lists the radius {r}; give radii in mm > 0"),
            ));
        }
        for (i, n) in self.refine.iter().enumerate() {
            if TRAINED.contains(n) || self.refine[..i].contains(n) {
                return Err(Error::setting(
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
                return Err(Error::setting(
                    ctx,
                    format!("mirror lists {n}, which {why}; give true, false or sided classified landmarks"),
                ));
            }
        }
        Ok(())
    }

    /// Checks the counts and sizes against their bounds ([`crate::limits`]).
    fn check_counts(&self, ctx: &str) -> Result<()> {
        if self.cluster_size == 0 {
            return Err(Error::setting(ctx, "cluster_size = 0; give at least 1"));
        }
        use crate::limits as l;
        let bound = |k: &str, v: usize, lo: u64, hi: u64| {
            l::count(k, v as u64, lo, hi).map_err(|e| Error::setting(ctx, e.into_message()))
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
            return Err(Error::setting(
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
        Ok(())
    }

    pub(super) fn band(&self, name: LandmarkName) -> Band {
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
    pub(super) fn classified(&self) -> Vec<LandmarkName> {
        TRAINED.iter().chain(&self.refine).copied().collect()
    }

    pub(super) fn trains(&self, c: ClassifierChoice) -> bool {
        self.train_both || self.classifier == c
    }
}
