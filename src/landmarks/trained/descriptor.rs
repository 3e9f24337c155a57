//! What the classifiers see of a scan: the per-vertex descriptor layout,
//! its check against the features given, the scan as a [`Source`]
//! (mesh, features, depth map, holes), the mirrored descriptor, and the
//! thin-plate warp through the control landmarks that training and
//! detection share.

use super::params::MIN_CONTROL;
use super::params::{Feature, TrainParams};
use crate::error::{Error, Result};
use crate::geometry::depthmap::DepthMap;
use crate::geometry::features::VertexFeatures;
use crate::geometry::topology::{hole_vertices, VertexTriangles};
use crate::geometry::tps::Tps;
use crate::landmarks::{LandmarkName, Landmarks};
use crate::mesh::{self, Mesh};
use std::cell::OnceCell;

/// The largest hole distance in the descriptor (mm): farther vertices, and
/// every vertex of a scan without holes, read this.
pub const HOLE_MAX_MM: f64 = 10.0;

/// Directions per relief ring.
pub const RELIEF_DIRECTIONS: usize = 8;

/// Grid spacing of the depth map the relief is read from (mm).
const RELIEF_CELL_MM: f64 = 0.5;

/// The descriptor layout for these settings and colour availability.
pub(super) fn layout(params: &TrainParams, colour: bool) -> Vec<Feature> {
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
pub(super) fn check_features(
    layout: &[Feature],
    f: &VertexFeatures,
    n: usize,
    ctx: &str,
) -> Result<()> {
    let lens = [
        f.k1.len(),
        f.k2.len(),
        f.gaussian.len(),
        f.shape_index.len(),
    ];
    if lens.iter().any(|&l| l != n) {
        return Err(Error::input(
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
                return Err(Error::input(
                    ctx,
                    "the model's descriptor uses colour (hue, saturation) but this face has no vertex colours; \
                     use a model trained without colour (use_colour = false, or uncoloured training faces)",
                ))
            }
            Some(h) if h.len() != n => {
                return Err(Error::input(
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
                return Err(Error::input(
                    ctx,
                    "the descriptor uses heat-kernel signatures but these features have none; \
                     compute them (compute_features with hks.eigenpairs > 0) or drop hks_steps",
                ))
            }
            Some(h) => {
                let missing = steps.iter().copied().find(|&s| h.slot(s).is_none());
                if max >= h.times.len() || missing.is_some() || h.values.len() != n * h.steps.len()
                {
                    return Err(Error::input(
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
    pub(super) features: &'a VertexFeatures,
    pub(super) mesh: &'a Mesh,
    radii: &'a [f64],
    depth: OnceCell<DepthMap>,
    incident: OnceCell<VertexTriangles>,
    holes: OnceCell<Vec<[f64; 3]>>,
}

impl<'a> Source<'a> {
    pub(super) fn new(
        radii: &'a [f64],
        mesh: &'a Mesh,
        features: &'a VertexFeatures,
    ) -> Source<'a> {
        Source {
            features,
            mesh,
            radii,
            depth: OnceCell::new(),
            incident: OnceCell::new(),
            holes: OnceCell::new(),
        }
    }

    pub(super) fn incident(&self) -> &VertexTriangles {
        self.incident
            .get_or_init(|| VertexTriangles::new(self.mesh.n_vertices(), &self.mesh.triangles))
    }

    /// Appends vertex `v`'s descriptor to `out` (features checked
    /// beforehand). A relief offset off the surface reads as a drop of the
    /// ring's radius.
    pub(super) fn descriptor(&self, layout: &[Feature], v: usize, out: &mut Vec<f64>) {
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
pub(super) fn diameter(m: &Mesh) -> f64 {
    m.bounds().map_or(0.0, |(lo, hi)| {
        (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max)
    })
}

/// The `k` vertices nearest `p` by (distance, index), nearest first.
pub(super) fn nearest(positions: &[[f64; 3]], p: [f64; 3], k: usize) -> Vec<(f64, u32)> {
    let d: Vec<(f64, u32)> = positions
        .iter()
        .enumerate()
        .map(|(i, q)| (mesh::dist(p, *q), i as u32))
        .collect();
    crate::landmarks::first_k(d, k, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
}

/// The control names used for one face: `wanted` present on both sets.
pub(super) fn control_names(
    wanted: &[LandmarkName],
    a: &Landmarks,
    b: &Landmarks,
) -> Vec<LandmarkName> {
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
pub(super) fn fit_warp(
    ctx: &str,
    names: &[LandmarkName],
    scan: &Landmarks,
    reference: &Landmarks,
    params: &TrainParams,
) -> Result<Tps> {
    if names.len() < MIN_CONTROL {
        let have: Vec<&str> = names.iter().map(|n| n.as_str()).collect();
        return Err(Error::input(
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
        return Err(Error::input(
            ctx,
            "a control landmark is not finite; check the landmark files",
        ));
    }
    Tps::fit(&src, &dst, None, params.tps_lambda, params.tps_poly).map_err(|e| e.within(ctx))
}

/// Where each entry of a descriptor reflected in x comes from: entry `i`
/// of the reflection is entry `perm[i]` of the original. Relief direction
/// k (angle 45 k degrees from +x toward +z) becomes direction 4 - k
/// (mod 8); every other entry is unchanged by a reflection.
pub(super) fn mirror_permutation(layout: &[Feature]) -> Vec<usize> {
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
