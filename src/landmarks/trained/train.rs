//! Offline training ([`train`]): the training faces warped onto the
//! reference, the seeds, the positive and negative samples per landmark,
//! the classifiers and their cross-validation, the expert offsets.

use super::descriptor::{
    check_features, control_names, diameter, fit_warp, layout, mirror_permutation, nearest, Source,
};
use super::detect::offsets_and_refine;
use super::model::FORMAT_VERSION;
use super::model::{ExpertOffset, LandmarkModel, TrainedModel};
use super::params::{ClassifierChoice, Feature, TrainParams};
use super::params::{EXPERT, TRAINED};
use crate::error::{Error, Result};
use crate::geometry::features::VertexFeatures;
use crate::landmarks::shape::ShapeModel;
use crate::landmarks::{LandmarkName, Landmarks};
use crate::learn::{self, Classifier, ClassifierSpec, CvOptions, CvReport, Samples, Standardiser};
use crate::mesh::{self, Mesh};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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
    /// (`None`: the ground truth); with [`ControlSource::Detected`](super::ControlSource::Detected), the
    /// expert rules' landmarks, as online.
    pub control: Option<&'a Landmarks>,
}

/// The median offsets of the expert landmarks over `faces` (see
/// [`TrainParams::expert_offsets`]).
fn expert_offsets(faces: &[TrainingFace]) -> Result<Vec<ExpertOffset>> {
    if let Some(f) = faces.iter().find(|f| f.control.is_none()) {
        return Err(Error::setting(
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
        return Err(Error::input(&ctx, "the mesh has no vertices"));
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
        return Err(Error::input(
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
/// [`MIN_CONTROL`](super::MIN_CONTROL) control landmarks shared with the reference, features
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
        return Err(Error::input(ctx, "no training faces; give at least one"));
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
                let c = refined_control(&model, f).map_err(|e| e.within(&ctx))?;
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
        return Err(Error::input(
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
        Error::input(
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
                    .map_err(|e| Error::input(&ctx, format!("{e} (or set cv_folds = 0)")))?,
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
