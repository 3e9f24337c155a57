//! The trained model ([`TrainedModel`]): its per-landmark classifiers and
//! seeds, the learnt expert offsets, and its file (JSON, versioned,
//! hashed, validated on load).

use super::descriptor::{layout, Source};
use super::params::TRAINED;
use super::params::{ClassifierChoice, Feature, TrainParams};
use crate::error::{Error, Location, Result};
use crate::geometry::features::VertexFeatures;
use crate::landmarks::shape::ShapeModel;
use crate::landmarks::{LandmarkName, Landmarks};
use crate::learn::{Classifier, ClassifierSpec, Standardiser};
use crate::mesh::{self, Mesh};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Version of the model file layout; [`TrainedModel::load`] refuses others.
pub const FORMAT_VERSION: u32 = 1;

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
    /// The settings it was trained with (online ones are the defaults of [`detect`](fn@super::detect)).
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
    pub expert: Option<crate::landmarks::expert::ExpertParams>,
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

impl TrainedModel {
    /// The model file's bytes: pretty JSON, fields in declaration order and
    /// floats in shortest round-trip form, so equal models give equal bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut b = serde_json::to_vec_pretty(self)
            .map_err(|e| Error::output("trained landmark model", e.to_string()))?;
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
            Error::input("trained landmark model", format!("{field}: {m}"))
        })?;
        if let Some(e) = &self.expert {
            e.validate().map_err(|m| {
                Error::input(
                    "trained landmark model",
                    format!("expert: {}", m.into_message()),
                )
            })?;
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
        .map_err(|e| ("reference_vertices".to_string(), e.into_message()))?;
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
        self.check_classifiers()
    }

    /// Checks every landmark's seed, standardiser and classifiers against
    /// the descriptor's length and the settings.
    fn check_classifiers(&self) -> std::result::Result<(), (String, String)> {
        let retrain = "; retrain the model";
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
                .map_err(|e| part(format!("{at}.standardiser"), e.into_message()))?;
            for ((choice, spec), (field, c)) in specs
                .iter()
                .zip([("mlp", &l.mlp), ("adaboost", &l.adaboost)])
            {
                match c {
                    Some(c) => c
                        .check(d, spec)
                        .map_err(|e| part(format!("{at}.{field}"), e.into_message()))?,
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

impl<'a> Source<'a> {
    /// The face `mesh` with `features`, read with `model`'s descriptor.
    pub(crate) fn of(
        model: &'a TrainedModel,
        mesh: &'a Mesh,
        features: &'a VertexFeatures,
    ) -> Source<'a> {
        Source::new(&model.params.relief, mesh, features)
    }
}
