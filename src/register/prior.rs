//! Model-guided registration (issue 17): the corpus's shape model as a
//! prior on where the reference's vertices belong on a scan.
//!
//! A geometric fit (spline, refit, normal rays) makes the surfaces meet,
//! but on smooth regions (cheeks, forehead, the sides) nothing in the
//! surface says where vertex *i* belongs, and vertices slide. A PCA model
//! of faces already registered does say it: a face is
//! `x = T(mean + U b)` with a pose `T` and coefficients `b` whose
//! components are independent with variances `lambda`. [`fit`] runs after
//! the spline and its refit and before the normal-ray ICP. Round 0 takes
//! the current vertices as targets (whole offsets); every later round takes
//! each model vertex's closest scan point (refused beyond
//! `max_distance_mm`, across a normal disagreement over
//! `max_normal_angle_deg` or on the scan's border) and, by default, only
//! the distance along the scan's normal there. Each round is one
//! Gauss-Newton step for the pose (a small rotation and translation about
//! the instance's centroid, and a scale step with a similarity model) and
//! the coefficients together, minimising
//! `sum_j (e_j . (s_j - y_j))² + w_l sum_l |s_l - y_l|² + sigma² sum_i b_i² / lambda_i`
//! over the matches `j` (direction `e_j`), the landmarks `l` and the
//! coefficients, with `sigma = noise_mm`: the maximum a posteriori fit
//! under a Gaussian prior, the posterior mean of a Gaussian process with a
//! PCA kernel (Lüthi et al. 2018). Alternating a point-to-point pose with
//! the coefficients was tried first and converged slowly (2.31 mm after
//! 10 rounds, 2.19 after 60, against 2.14 after 3 joint steps with the
//! same noise, on the development faces; docs/registration.md).
//!
//! A vertex the scan does not reach takes its place from the model
//! instead of staying where the spline left it. The model's vertices take
//! the instance; the reference's other vertices (the back of the head, the
//! neck: a model of the face regions does not cover them) take the
//! model's move where they border it, fading with the distance: their
//! displacement is the mean of their neighbours', `carry_passes` times
//! from zero, with the model's vertices held (a harmonic extension cut off
//! after as many rings). A spline through the model's vertices was tried
//! first and failed its test: it extrapolates a local correction across
//! the whole head. The ICP then only closes the remaining distance along
//! the normals.

use crate::anatomy::{LandmarkName, Landmarks};
use crate::error::{Error, Result};
use crate::geometry::spatial::SurfaceIndex;
use crate::geometry::tps::{self, Alignment};
use crate::mesh::{self, Adjacency, Mesh};
use crate::shape_model::file::ModelFile;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `[register.prior]`: how a shape model guides the registration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PriorParams {
    /// Closest-point rounds after round 0 (0: the model only projects
    /// the spline's result).
    pub iterations: u32,
    /// Components used, the first ones (0: all the model has).
    pub components: usize,
    /// The noise of one vertex match (mm): the prior's weight against the
    /// data. Smaller trusts the scan more.
    pub noise_mm: f64,
    /// The weight of a landmark against one vertex match.
    pub landmark_weight: f64,
    /// Matches farther than this (mm) are refused.
    pub max_distance_mm: f64,
    /// Matches whose normals differ by more than this are refused (degrees).
    pub max_normal_angle_deg: f64,
    /// Refuse matches on triangles touching the scan's boundary.
    pub exclude_border: bool,
    /// Rings over which the model's move fades into the vertices it does
    /// not cover (0: they stay where the spline put them).
    pub carry_passes: u32,
    /// What a match constrains: `plane` (default: only the distance along
    /// the scan's normal, so a match on a smooth region says nothing about
    /// where along the surface the vertex belongs, and the model decides)
    /// or `point` (the whole offset to the closest point).
    pub distance: MatchDistance,
}

/// The distance a vertex match measures in the model fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MatchDistance {
    /// Along the scan's normal at the closest point.
    Plane,
    /// To the closest point.
    Point,
}

impl Default for PriorParams {
    fn default() -> Self {
        PriorParams {
            iterations: 5,
            components: 0,
            noise_mm: 0.3,
            landmark_weight: 100.0,
            max_distance_mm: 10.0,
            max_normal_angle_deg: 60.0,
            exclude_border: true,
            carry_passes: 20,
            distance: MatchDistance::Plane,
        }
    }
}

impl PriorParams {
    /// Whether every setting has its default.
    pub fn is_default(&self) -> bool {
        *self == PriorParams::default()
    }

    /// Checks ranges; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::limits::{count, PRIOR_ITERATIONS};
        count(
            "register.prior.iterations",
            self.iterations.into(),
            0,
            PRIOR_ITERATIONS,
        )?;
        let positive = |k: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Error::setting(
                    "register.prior",
                    format!("register.prior.{k} must be > 0, not {v}"),
                ))
            }
        };
        positive("noise_mm", self.noise_mm)?;
        positive("landmark_weight", self.landmark_weight)?;
        positive("max_distance_mm", self.max_distance_mm)?;
        if !(0.0..=180.0).contains(&self.max_normal_angle_deg) {
            return Err(Error::setting(
                "register.prior",
                format!(
                    "register.prior.max_normal_angle_deg must be in [0, 180], not {}",
                    self.max_normal_angle_deg
                ),
            ));
        }
        count(
            "register.prior.carry_passes",
            self.carry_passes.into(),
            0,
            crate::limits::ICP_SMOOTH_PASSES,
        )
    }
}

/// Largest mean distance (as a share of the reference's bounding-box
/// diagonal) between a model's mean and the reference's vertices after a
/// similarity fit: a model of this reference differs from it by one face's
/// variation (a few mm on a 250 mm head); one of another mesh with the same
/// vertex count, by the size of the face.
pub const MAX_MEAN_OFFSET: f64 = 0.05;

/// Fewest components a guiding model should have: with models of 20
/// Surrey faces (19 components) the guided registration was no better than
/// without one, even with a model of the faces' true shapes; with 40 it
/// gained a fifth, with 60 a quarter (docs/registration.md).
pub const FEW_COMPONENTS: usize = 30;

/// A shape model prepared as the prior of one reference.
pub struct ModelPrior {
    /// Where the model was read from (for reports).
    pub source: String,
    /// The reference vertex of each model vertex.
    vertices: Vec<u32>,
    /// The model's mean, one point per model vertex.
    mean: Vec<[f64; 3]>,
    /// The components as the columns of a `3 V x K` matrix.
    basis: DMatrix<f64>,
    /// Their variances (mm²).
    variances: Vec<f64>,
    /// The model's alignment: the pose's kind.
    alignment: Alignment,
    /// Triangles over model vertices (for normals).
    triangles: Vec<[u32; 3]>,
    /// The reference landmarks as model-vertex corners and barycentric
    /// weights (those whose triangle the model covers).
    landmarks: BTreeMap<LandmarkName, ([u32; 3], [f64; 3])>,
    /// The reference's vertex count.
    reference_vertices: usize,
}

impl ModelPrior {
    /// Prepares the model `file` (read by [`crate::shape_model::file::read`])
    /// as the prior of the reference `mesh` with `landmarks` (canonical
    /// frame, mm), using its first `components` components (0: all).
    /// Refuses a model whose vertices the reference does not have, or whose
    /// mean is not this reference's face.
    pub fn new(
        file: ModelFile,
        mesh: &Mesh,
        landmarks: &Landmarks,
        components: usize,
    ) -> Result<Self> {
        let source = file.path.display().to_string();
        let bad = |m: String| Error::input(source.clone(), m);
        let n = mesh.n_vertices();
        if let Some(&v) = file.vertices.iter().find(|&&v| v as usize >= n) {
            return Err(bad(format!(
                "the model covers reference vertex {v}, but the reference has {n} vertices; the model was built on another reference (give the reference of the corpus it comes from)"
            )));
        }
        let model = &file.model;
        let k = match components {
            0 => model.n_components(),
            c => c.min(model.n_components()),
        };
        let anchor: Vec<[f64; 3]> = file
            .vertices
            .iter()
            .map(|&v| mesh.positions[v as usize])
            .collect();
        let t = tps::align(&model.mean, &anchor, Alignment::Similarity)?;
        let moved: Vec<[f64; 3]> = model
            .mean
            .iter()
            .map(|p| tps::apply_linear(&t, *p))
            .collect();
        let offset = crate::shape_model::mean_distance(&moved, &anchor);
        let extent = mesh.bounds().map_or(0.0, |(lo, hi)| mesh::dist(lo, hi));
        if !(offset <= MAX_MEAN_OFFSET * extent) {
            return Err(bad(format!(
                "the model's mean lies {offset:.1} mm (mean per vertex) from the reference's vertices, more than {:.1} mm ({} % of the reference's extent); the model was built on another reference with the same vertex count",
                MAX_MEAN_OFFSET * extent,
                100.0 * MAX_MEAN_OFFSET
            )));
        }
        let nv = model.n_vertices();
        let basis = DMatrix::from_fn(3 * nv, k, |r, c| model.components[c][r / 3][r % 3]);
        // The reference landmarks on the model's triangles.
        let mut model_index = vec![u32::MAX; n];
        for (i, &v) in file.vertices.iter().enumerate() {
            model_index[v as usize] = i as u32;
        }
        let index = crate::geometry::spatial::SurfaceIndex::new(mesh)?;
        let mut lms = BTreeMap::new();
        for (name, p) in &landmarks.0 {
            let hit = index.closest(*p);
            let corners = mesh.triangles[hit.triangle as usize].map(|v| model_index[v as usize]);
            if corners.iter().all(|&c| c != u32::MAX) {
                lms.insert(*name, (corners, hit.bary));
            }
        }
        Ok(ModelPrior {
            source,
            vertices: file.vertices,
            mean: model.mean.clone(),
            basis,
            variances: model.variances[..k].to_vec(),
            alignment: model.alignment,
            triangles: file.triangles,
            landmarks: lms,
            reference_vertices: n,
        })
    }

    /// Components used.
    pub fn n_components(&self) -> usize {
        self.variances.len()
    }

    /// A warning when the model is too small to guide well
    /// ([`FEW_COMPONENTS`]).
    pub fn warning(&self) -> Option<String> {
        (self.n_components() < FEW_COMPONENTS).then(|| {
            format!(
                "the registration's shape model {} has {} components (from at most {} faces): with models of 20 faces the guided registration was no better than without one (docs/registration.md#model-guided-registration)",
                self.source,
                self.n_components(),
                self.n_components() + 1
            )
        })
    }

    /// Model vertices.
    pub fn n_vertices(&self) -> usize {
        self.vertices.len()
    }

    /// The reference landmarks the prior can hold (their triangle is
    /// modelled).
    pub fn landmark_names(&self) -> Vec<LandmarkName> {
        self.landmarks.keys().copied().collect()
    }

    /// `mean + U b` (model frame).
    fn instance(&self, b: &[f64]) -> Vec<[f64; 3]> {
        let d = &self.basis * DVector::from_column_slice(b);
        self.mean
            .iter()
            .enumerate()
            .map(|(j, m)| [m[0] + d[3 * j], m[1] + d[3 * j + 1], m[2] + d[3 * j + 2]])
            .collect()
    }
}

/// What the model fit did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PriorFit {
    /// Accepted closest-point matches per round after round 0.
    pub matches: Vec<u32>,
    /// The fitted coefficients (mm), the first `K` used.
    pub coefficients: Vec<f64>,
    /// The landmarks that held the fit.
    pub landmarks: u32,
}

/// The rotation by the vector `w` (its length in radians), as rows.
fn rodrigues(w: [f64; 3]) -> [[f64; 3]; 3] {
    let t = mesh::norm(w);
    let k = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let (a, b) = if t < 1e-12 {
        (1.0, 0.5)
    } else {
        (t.sin() / t, (1.0 - t.cos()) / (t * t))
    };
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let kk: f64 = (0..3).map(|m| k[i][m] * k[m][j]).sum();
            *v = if i == j { 1.0 } else { 0.0 } + a * k[i][j] + b * kk;
        }
    }
    r
}

/// A vertex's target: the point, and the scan's normal there for a plane
/// match (none for a point match).
type Target = Option<([f64; 3], Option<[f64; 3]>)>;

fn barycentre(p: &[[f64; 3]], c: [u32; 3], w: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for k in 0..3 {
        out = mesh::add(out, mesh::scale(p[c[k] as usize], w[k]));
    }
    out
}

/// Fits `prior` to the scan indexed by `scan` from the reference's
/// current vertices `x` (moved in place; `adjacency` is the reference's),
/// with the scan's landmarks `scan_landmarks` for the names in `names`.
pub fn fit(
    prior: &ModelPrior,
    x: &mut [[f64; 3]],
    adjacency: &Adjacency,
    scan: &SurfaceIndex,
    scan_landmarks: &Landmarks,
    names: &[LandmarkName],
    p: &PriorParams,
) -> Result<PriorFit> {
    if x.len() != prior.reference_vertices {
        return Err(Error::input(
            "model prior",
            format!(
                "{} vertices, the model's reference has {}",
                x.len(),
                prior.reference_vertices
            ),
        ));
    }
    let k = prior.n_components();
    let start: Vec<[f64; 3]> = prior.vertices.iter().map(|&v| x[v as usize]).collect();
    let lms: Vec<([u32; 3], [f64; 3], [f64; 3])> = names
        .iter()
        .filter_map(|n| {
            let (c, w) = prior.landmarks.get(n)?;
            Some((*c, *w, scan_landmarks.get(*n)?))
        })
        .collect();
    let sigma2 = p.noise_mm * p.noise_mm;
    let mut b = vec![0.0; k];
    let mut pose = tps::align(&prior.mean, &start, prior.alignment)?;
    let mut matches = Vec::new();
    // The unknowns of a round: a small rotation (3) and translation (3)
    // about the instance's centroid, a scale step with a similarity
    // model, then the K coefficient steps.
    let np = if prior.alignment == Alignment::Similarity {
        7
    } else {
        6
    };
    for round in 0..=p.iterations {
        let inst = prior.instance(&b);
        let s: Vec<[f64; 3]> = inst.iter().map(|q| tps::apply_linear(&pose, *q)).collect();
        // Round 0 holds every vertex where the spline put it (a point
        // match); later rounds match the scan.
        let targets: Vec<Target> = if round == 0 {
            start.iter().map(|q| Some((*q, None))).collect()
        } else {
            let t = scan_targets(scan, &s, &prior.triangles, p);
            matches.push(t.iter().filter(|t| t.is_some()).count() as u32);
            t
        };
        let matched = targets.iter().filter(|t| t.is_some()).count();
        if matched + lms.len() < 3 {
            return Err(Error::numerical(
                "model prior",
                format!(
                    "{matched} vertex matches and {} landmarks in round {round}; the model cannot be placed (the scan is too far from the spline's face)",
                    lms.len()
                ),
            ));
        }
        // One Gauss-Newton step for pose and coefficients together
        // (`linearised_system`), the coefficients under their prior.
        let c = mesh::centroid(&s);
        let (g, r) =
            linearised_system(prior, &s, c, &targets, &lms, &pose.0, np, p.landmark_weight);
        let mut normal = g.tr_mul(&g);
        let mut rhs = g.tr_mul(&r);
        for (i, l) in prior.variances.iter().enumerate() {
            normal[(np + i, np + i)] += sigma2 / l;
            rhs[np + i] -= sigma2 * b[i] / l;
        }
        let step: Vec<f64> = normal
            .cholesky()
            .ok_or_else(|| {
                Error::numerical(
                    "model prior",
                    "the normal equations are not positive definite (too few matches to place the model)",
                )
            })?
            .solve(&rhs)
            .iter()
            .copied()
            .collect();
        pose = stepped_pose(&pose, &step, c, np);
        for (bi, db) in b.iter_mut().zip(&step[np..]) {
            *bi += db;
        }
    }
    let fitted: Vec<[f64; 3]> = prior
        .instance(&b)
        .iter()
        .map(|q| tps::apply_linear(&pose, *q))
        .collect();
    carry_moves(x, prior, &fitted, &start, adjacency, p.carry_passes);
    Ok(PriorFit {
        matches,
        coefficients: b,
        landmarks: lms.len() as u32,
    })
}

/// The scan point (and, for a plane match, the scan's normal) each vertex
/// of the placed instance `s` matches: the closest scan point within
/// `max_distance_mm` whose normal agrees with the instance's (and, with
/// `exclude_border`, off the scan's border), else none.
fn scan_targets(
    scan: &SurfaceIndex,
    s: &[[f64; 3]],
    triangles: &[[u32; 3]],
    p: &PriorParams,
) -> Vec<Target> {
    let cos_max = p.max_normal_angle_deg.to_radians().cos();
    let normals = mesh::vertex_normals(s, triangles);
    let plane = p.distance == MatchDistance::Plane;
    s.par_iter()
        .zip(normals.par_iter())
        .map(|(q, n)| {
            let h = scan.closest(*q);
            let ok = h.t <= p.max_distance_mm
                && mesh::norm(*n) > 0.0
                && mesh::dot(h.normal, *n) >= cos_max
                && !(p.exclude_border && scan.on_border(h.triangle));
            ok.then_some((h.point, plane.then_some(h.normal)))
        })
        .collect()
}

/// One linearised least-squares step for pose and coefficients together
/// (Gauss-Newton) about the placed instance `s` with centroid `c`: a row
/// per direction `e` of a match at the current point `q` with target `y`
/// reads `e . (w x (q - c) + dt + ds (q - c) + A U db) = e . (y - q)`,
/// `A` the pose's linear part; the landmarks' rows are weighted by the
/// square root of `landmark_weight`. Returns the matrix and right side.
#[allow(clippy::too_many_arguments)]
fn linearised_system(
    prior: &ModelPrior,
    s: &[[f64; 3]],
    c: [f64; 3],
    targets: &[Target],
    lms: &[([u32; 3], [f64; 3], [f64; 3])],
    a: &[[f64; 3]; 3],
    np: usize,
    landmark_weight: f64,
) -> (DMatrix<f64>, DVector<f64>) {
    let k = prior.n_components();
    let n_rows = |t: &Target| match t {
        Some((_, Some(_))) => 1,
        Some((_, None)) => 3,
        None => 0,
    };
    let rows = targets.iter().map(n_rows).sum::<usize>() + 3 * lms.len();
    let mut g = DMatrix::<f64>::zeros(rows, np + k);
    let mut r = DVector::<f64>::zeros(rows);
    let mut at = 0;
    let mut put =
        |at: usize, e: [f64; 3], q: [f64; 3], y: [f64; 3], w: f64, corners: &[(usize, f64)]| {
            let d = mesh::sub(q, c);
            let rot = mesh::cross(d, e);
            for m in 0..3 {
                g[(at, m)] = w * rot[m];
                g[(at, 3 + m)] = w * e[m];
            }
            if np == 7 {
                g[(at, 6)] = w * mesh::dot(e, d);
            }
            // A U_j db along e: (Aᵀ e) . U_j db.
            let m = [0, 1, 2].map(|col| (0..3).map(|row| a[row][col] * e[row]).sum::<f64>());
            for col in 0..k {
                let mut v = 0.0;
                for &(j, bw) in corners {
                    for (ax, mv) in m.iter().enumerate() {
                        v += bw * mv * prior.basis[(3 * j + ax, col)];
                    }
                }
                g[(at, np + col)] = w * v;
            }
            r[at] = w * mesh::dot(e, mesh::sub(y, q));
        };
    const AXES: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (j, t) in targets.iter().enumerate() {
        match t {
            None => {}
            Some((y, Some(n))) => {
                put(at, *n, s[j], *y, 1.0, &[(j, 1.0)]);
                at += 1;
            }
            Some((y, None)) => {
                for e in AXES {
                    put(at, e, s[j], *y, 1.0, &[(j, 1.0)]);
                    at += 1;
                }
            }
        }
    }
    let sw = landmark_weight.sqrt();
    for (corner, bw, l) in lms {
        let q = barycentre(s, *corner, *bw);
        let corners: Vec<(usize, f64)> = (0..3).map(|m| (corner[m] as usize, bw[m])).collect();
        for e in AXES {
            put(at, e, q, *l, sw, &corners);
            at += 1;
        }
    }
    (g, r)
}

/// The pose after a step: the small rotation `step[0..3]` (and with a
/// similarity model the scale step `step[6]`) about `c`, then the
/// translation `step[3..6]`.
fn stepped_pose(
    pose: &([[f64; 3]; 3], [f64; 3]),
    step: &[f64],
    c: [f64; 3],
    np: usize,
) -> ([[f64; 3]; 3], [f64; 3]) {
    let a = pose.0;
    let turn = rodrigues([step[0], step[1], step[2]]);
    let f = if np == 7 { 1.0 + step[6] } else { 1.0 };
    let fa = [0, 1, 2]
        .map(|row| [0, 1, 2].map(|col| f * (0..3).map(|m| turn[row][m] * a[m][col]).sum::<f64>()));
    let tc = mesh::sub(pose.1, c);
    let moved = [0, 1, 2].map(|row| f * mesh::dot(turn[row], tc));
    (
        fa,
        mesh::add(mesh::add(moved, c), [step[3], step[4], step[5]]),
    )
}

/// Moves `x` by the fit: each vertex the model covers from its `start` to
/// its `fitted` place; the vertices it does not cover take its move where
/// they border it, fading over `carry_passes` rings of `adjacency`.
fn carry_moves(
    x: &mut [[f64; 3]],
    prior: &ModelPrior,
    fitted: &[[f64; 3]],
    start: &[[f64; 3]],
    adjacency: &Adjacency,
    carry_passes: u32,
) {
    let nv = prior.n_vertices();
    let mut held = vec![false; x.len()];
    let mut d = vec![[0.0; 3]; x.len()];
    for (j, &v) in prior.vertices.iter().enumerate() {
        held[v as usize] = true;
        d[v as usize] = mesh::sub(fitted[j], start[j]);
    }
    if nv < x.len() {
        for _ in 0..carry_passes {
            let next: Vec<[f64; 3]> = (0..x.len())
                .map(|v| {
                    let ring = adjacency.neighbours(v);
                    if held[v] || ring.is_empty() {
                        return d[v];
                    }
                    let sum = ring
                        .iter()
                        .fold([0.0; 3], |a, &u| mesh::add(a, d[u as usize]));
                    mesh::scale(sum, 1.0 / ring.len() as f64)
                })
                .collect();
            d = next;
        }
    }
    for (q, dv) in x.iter_mut().zip(&d) {
        *q = mesh::add(*q, *dv);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shape_model::ShapeModel;

    const N: usize = 25;

    /// A bumpy patch on an `N x N` grid, 100 mm across.
    fn patch() -> Mesh {
        let mut pos = Vec::new();
        for j in 0..N {
            for i in 0..N {
                let x = -50.0 + 100.0 * i as f64 / (N - 1) as f64;
                let y = -50.0 + 100.0 * j as f64 / (N - 1) as f64;
                pos.push([x, y, 20.0 * (-(x * x + y * y) / 800.0).exp()]);
            }
        }
        let mut tri = Vec::new();
        for j in 0..N - 1 {
            for i in 0..N - 1 {
                let a = (j * N + i) as u32;
                let (b, c) = (a + 1, a + N as u32);
                tri.push([a, b, c + 1]);
                tri.push([a, c + 1, c]);
            }
        }
        Mesh::new(pos, tri)
    }

    /// Two orthonormal directions: bumps off the centre, along z.
    fn components(m: &Mesh) -> Vec<Vec<[f64; 3]>> {
        let bump = |cx: f64, cy: f64| -> Vec<[f64; 3]> {
            m.positions
                .iter()
                .map(|p| {
                    let r2 = (p[0] - cx).powi(2) + (p[1] - cy).powi(2);
                    [0.0, 0.0, (-r2 / 300.0).exp()]
                })
                .collect()
        };
        let unit = |u: Vec<[f64; 3]>| {
            let l = crate::shape_model::dot(&u, &u).sqrt();
            u.iter()
                .map(|p| mesh::scale(*p, 1.0 / l))
                .collect::<Vec<_>>()
        };
        let u1 = unit(bump(-20.0, 15.0));
        let u2 = bump(20.0, -10.0);
        let c = crate::shape_model::dot(&u1, &u2);
        let u2 = unit(
            u2.iter()
                .zip(&u1)
                .map(|(a, b)| mesh::sub(*a, mesh::scale(*b, c)))
                .collect(),
        );
        vec![u1, u2]
    }

    fn model_file(m: &Mesh) -> ModelFile {
        ModelFile {
            path: "test model".into(),
            model: ShapeModel {
                mean: m.positions.clone(),
                components: components(m),
                variances: vec![400.0, 100.0],
                total_variance: 500.0,
                alignment: Alignment::Rigid,
            },
            vertices: (0..m.n_vertices() as u32).collect(),
            triangles: m.triangles.clone(),
        }
    }

    fn landmarks(m: &Mesh) -> Landmarks {
        let mut l = Landmarks::new();
        let picks = [0, N - 1, N * (N - 1), N * N - 1, N * (N / 2) + N / 2];
        for (k, &v) in picks.iter().enumerate() {
            l.insert(LandmarkName::ALL[k], m.positions[v]);
        }
        l
    }

    /// A rigid motion: 0.2 rad about z, then a shift.
    fn pose(p: [f64; 3]) -> [f64; 3] {
        let (s, c) = 0.2f64.sin_cos();
        [
            c * p[0] - s * p[1] + 5.0,
            s * p[0] + c * p[1] - 3.0,
            p[2] + 2.0,
        ]
    }

    /// The reference, the prior, and a scan that is the instance `b` of
    /// the model under [`pose`] (with only the triangles `keep` accepts).
    fn setup(
        b: [f64; 2],
        keep: impl Fn(&[[f64; 3]], &[u32; 3]) -> bool,
    ) -> (Mesh, ModelPrior, Mesh, Vec<[f64; 3]>) {
        let reference = patch();
        let file = model_file(&reference);
        let truth: Vec<[f64; 3]> = file.model.instance(&b).into_iter().map(pose).collect();
        let prior = ModelPrior::new(file, &reference, &landmarks(&reference), 0).unwrap();
        let tris = reference
            .triangles
            .iter()
            .filter(|t| keep(&truth, t))
            .copied()
            .collect();
        (reference, prior, Mesh::new(truth.clone(), tris), truth)
    }

    fn run(
        reference: &Mesh,
        prior: &ModelPrior,
        scan: &Mesh,
        truth: &[[f64; 3]],
        p: &PriorParams,
    ) -> Vec<[f64; 3]> {
        let idx = SurfaceIndex::new(scan).unwrap();
        let scan_lm = landmarks(reference).map(|q| {
            let v = reference.positions.iter().position(|r| *r == q).unwrap();
            truth[v]
        });
        let names: Vec<LandmarkName> = scan_lm.0.keys().copied().collect();
        let mut x: Vec<[f64; 3]> = reference.positions.iter().map(|q| pose(*q)).collect();
        fit(
            prior,
            &mut x,
            &reference.adjacency(),
            &idx,
            &scan_lm,
            &names,
            p,
        )
        .unwrap();
        x
    }

    fn worst(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| mesh::dist(*p, *q))
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_scan_that_is_a_model_instance_is_found() {
        let (reference, prior, scan, truth) = setup([100.0, -50.0], |_, _| true);
        let start: Vec<[f64; 3]> = reference.positions.iter().map(|q| pose(*q)).collect();
        assert!(worst(&start, &truth) > 10.0);
        for distance in [MatchDistance::Plane, MatchDistance::Point] {
            let p = PriorParams {
                noise_mm: 1e-3,
                iterations: 20,
                distance,
                ..Default::default()
            };
            let x = run(&reference, &prior, &scan, &truth, &p);
            let w = worst(&x, &truth);
            assert!(
                w < 1e-3,
                "{distance:?}: worst vertex {w} mm from the instance"
            );
        }
    }

    #[test]
    fn a_similarity_model_finds_the_scale_too() {
        let reference = patch();
        let mut file = model_file(&reference);
        file.model.alignment = Alignment::Similarity;
        let truth: Vec<[f64; 3]> = file
            .model
            .instance(&[100.0, -50.0])
            .into_iter()
            .map(|q| pose(mesh::scale(q, 1.1)))
            .collect();
        let prior = ModelPrior::new(file, &reference, &landmarks(&reference), 0).unwrap();
        let scan = Mesh::new(truth.clone(), reference.triangles.clone());
        let p = PriorParams {
            noise_mm: 1e-3,
            iterations: 20,
            ..Default::default()
        };
        let x = run(&reference, &prior, &scan, &truth, &p);
        let w = worst(&x, &truth);
        assert!(w < 1e-3, "worst vertex {w} mm from the scaled instance");
    }

    #[test]
    fn vertices_the_scan_does_not_reach_follow_the_model() {
        // The scan lacks everything left of x = 0; the model's components
        // tie the missing half to the seen one.
        let (reference, prior, scan, truth) = setup([100.0, -50.0], |t, tri| {
            tri.iter().all(|&v| t[v as usize][0] > 0.0)
        });
        let x = run(
            &reference,
            &prior,
            &scan,
            &truth,
            &PriorParams {
                noise_mm: 1e-3,
                iterations: 20,
                ..Default::default()
            },
        );
        let unseen: Vec<usize> = (0..truth.len()).filter(|&v| truth[v][0] < -10.0).collect();
        let start: Vec<[f64; 3]> = reference.positions.iter().map(|q| pose(*q)).collect();
        let err = |a: &[[f64; 3]]| {
            unseen
                .iter()
                .map(|&v| mesh::dist(a[v], truth[v]))
                .fold(0.0, f64::max)
        };
        assert!(err(&start) > 10.0, "{}", err(&start));
        assert!(err(&x) < 1e-2, "worst unseen vertex {} mm off", err(&x));
    }

    #[test]
    fn the_prior_pulls_toward_the_mean_as_the_noise_grows() {
        let (reference, prior, scan, truth) = setup([100.0, -50.0], |_, _| true);
        let start: Vec<[f64; 3]> = reference.positions.iter().map(|q| pose(*q)).collect();
        let mut last = 0.0;
        for noise in [1e-3, 10.0, 100.0, 1e4] {
            let x = run(
                &reference,
                &prior,
                &scan,
                &truth,
                &PriorParams {
                    noise_mm: noise,
                    ..Default::default()
                },
            );
            let w = worst(&x, &truth);
            assert!(w >= last - 1e-9, "noise {noise}: {w} < {last}");
            last = w;
        }
        let w0 = worst(&start, &truth);
        assert!(
            last > 0.9 * w0,
            "a huge noise should leave the mean: {last} against {w0}"
        );
    }

    #[test]
    fn a_model_of_another_reference_is_refused() {
        let reference = patch();
        let lm = landmarks(&reference);
        let mut file = model_file(&reference);
        file.vertices[N * N - 1] = 10 * (N * N) as u32;
        let e = ModelPrior::new(file, &reference, &lm, 0)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("built on another reference"), "{e}");
        let mut file = model_file(&reference);
        file.model.mean.rotate_left(7);
        let e = ModelPrior::new(file, &reference, &lm, 0)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("same vertex count"), "{e}");
    }

    #[test]
    fn vertices_the_model_does_not_cover_follow_its_fit() {
        // The model covers the vertices with y > -20 mm only; the rest of
        // the reference follows the fit through the carrying spline.
        let reference = patch();
        let full = model_file(&reference);
        let truth: Vec<[f64; 3]> = full
            .model
            .instance(&[100.0, -50.0])
            .into_iter()
            .map(pose)
            .collect();
        let keep: Vec<u32> = (0..reference.n_vertices() as u32)
            .filter(|&v| reference.positions[v as usize][1] > -20.0)
            .collect();
        let mut index = vec![u32::MAX; reference.n_vertices()];
        for (i, &v) in keep.iter().enumerate() {
            index[v as usize] = i as u32;
        }
        let pick = |u: &[[f64; 3]]| keep.iter().map(|&v| u[v as usize]).collect::<Vec<_>>();
        let file = ModelFile {
            path: "part".into(),
            model: ShapeModel {
                mean: pick(&full.model.mean),
                components: full.model.components.iter().map(|u| pick(u)).collect(),
                ..full.model.clone()
            },
            triangles: reference
                .triangles
                .iter()
                .map(|t| t.map(|v| index[v as usize]))
                .filter(|t| t.iter().all(|&v| v != u32::MAX))
                .collect(),
            vertices: keep.clone(),
        };
        let lm = landmarks(&reference);
        let prior = ModelPrior::new(file, &reference, &lm, 0).unwrap();
        let scan = Mesh::new(truth.clone(), reference.triangles.clone());
        let p = PriorParams {
            noise_mm: 1e-3,
            iterations: 20,
            ..Default::default()
        };
        let x = run(&reference, &prior, &scan, &truth, &p);
        let start: Vec<[f64; 3]> = reference.positions.iter().map(|q| pose(*q)).collect();
        let err = |a: &[[f64; 3]], modelled: bool| {
            let v: Vec<f64> = (0..truth.len())
                .filter(|&v| (index[v] != u32::MAX) == modelled)
                .map(|v| mesh::dist(a[v], truth[v]))
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        assert!(
            err(&x, true) < 1e-2,
            "modelled vertices {} mm off",
            err(&x, true)
        );
        assert!(
            err(&x, false) < err(&start, false),
            "the others moved from {} to {} mm",
            err(&start, false),
            err(&x, false)
        );
    }

    #[test]
    fn the_parameters_are_checked() {
        assert!(PriorParams::default().validate().is_ok());
        let bad = PriorParams {
            noise_mm: 0.0,
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().to_string().contains("noise_mm"));
        let bad = PriorParams {
            iterations: 100_000,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("iterations"));
    }
}
