//! Online detection ([`detect`], [`refine`]): the scan warped onto the
//! reference through its control landmarks, a cluster of scan vertices
//! per seed scored by the landmark's classifier, one point picked.

use super::descriptor::{check_features, control_names, fit_warp, nearest, Source};
use super::model::{LandmarkModel, TrainedModel};
use super::params::TRAINED;
use super::params::{ClassifierChoice, Pick};
use crate::error::{Error, Result};
use crate::geometry::features::VertexFeatures;
use crate::geometry::spatial::SurfaceIndex;
use crate::geometry::topology::VertexTriangles;
use crate::landmarks::{LandmarkName, Landmarks};
use crate::mesh::{self, Mesh};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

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
/// [`MIN_CONTROL`](super::MIN_CONTROL) control landmarks are shared with the reference, the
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
        return Err(Error::input(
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
                return Err(Error::input(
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
        Error::input(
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
        return Err(Error::input(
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
