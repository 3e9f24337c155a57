//! Fitting the average-face template to a scan: the template's points, the
//! scan as a target, a similarity transform found by point-to-plane ICP,
//! its score, the share of the template that lies on the scan, and the
//! left-right symmetry of the fit.

use super::rotation::{compose, rodrigues, rotate, transpose};
use crate::geometry::kdtree::PointTree;
use crate::landmarks::LandmarkName;
use crate::mesh::{self, Mesh};
use std::sync::OnceLock;

/// Fraction of the template's points whose pairs count in the fit and
/// its score (trimmed ICP).
pub(super) const KEEP: f64 = 0.7;

/// Template points of the coarse fit of every start, and of the fine fit
/// of the best (about).
pub(super) const COARSE_POINTS: usize = 250;

pub(super) const FINE_POINTS: usize = 700;

/// Distance (mm) within which an average face's point counts as lying on
/// the scan ([`Pose::share`](super::Pose::share)).
pub const FIT_TOL_MM: f64 = 3.0;

/// The range of the average face's scale in the fine fit: the generator's
/// faces span 0.92 to 1.08 in each axis; people more.
pub(super) const MIN_SCALE: f64 = 0.8;

pub(super) const MAX_SCALE: f64 = 1.25;

/// Scan vertices the fit pairs with (at most; a regular subsample): a
/// query off the surface costs in proportion to the points near it.
pub(super) const SCAN_POINTS: usize = 6_000;

/// A rotation (rows), translation and uniform scale: `p -> s R p + t`.
pub type Similarity = ([[f64; 3]; 3], [f64; 3], f64);

/// The average face's points and nose tip.
pub(super) struct Template {
    pub(super) coarse: Points,
    pub(super) fine: Points,
    pub(super) tip: [f64; 3],
    /// Fine point indices of the nose, the right eye, the left eye, the mouth.
    pub(super) regions: [Vec<usize>; 4],
}

/// Template points with their unit normals.
pub(super) struct Points {
    pub(super) p: Vec<[f64; 3]>,
    pub(super) n: Vec<[f64; 3]>,
}

/// Pairs whose normals (the template's turned by the pose, the scan
/// vertex's) make more than about 53 degrees do not count: an upside-down
/// fit meets the nose's underside with its top, the brow with the chin.
pub(super) const MIN_NORMAL_COS: f64 = 0.6;

pub(super) fn template() -> &'static Template {
    static T: OnceLock<Template> = OnceLock::new();
    T.get_or_init(|| {
        use crate::synth::face;
        let id = face::Identity::mean();
        let lm = face::landmarks(&id);
        let tip = lm.get(LandmarkName::Pronasal).unwrap_or([0.0; 3]);
        let chin = lm.get(LandmarkName::Pogonion).unwrap_or([0.0; 3]);
        let nasion = lm.get(LandmarkName::Nasion).unwrap_or([0.0; 3]);
        let (m, _) = face::sample_grid(&id, 20_000);
        let normals = m.vertex_normals();
        let region: Vec<([f64; 3], [f64; 3])> = m
            .positions
            .iter()
            .zip(&normals)
            .filter(|(p, n)| {
                p[2] >= chin[2] - 8.0
                    && p[2] <= nasion[2] + 35.0
                    && p[0].abs() <= 65.0
                    && n[1] > 0.3
            })
            .map(|(p, n)| (*p, *n))
            .collect();
        let every = |k: usize| {
            let stride = (region.len() / k).max(1);
            Points {
                p: region.iter().map(|x| x.0).step_by(stride).collect(),
                n: region.iter().map(|x| x.1).step_by(stride).collect(),
            }
        };
        let fine = every(FINE_POINTS);
        let get = |n: LandmarkName| lm.get(n).unwrap_or([0.0; 3]);
        let mid = |a: LandmarkName, b: LandmarkName| mesh::scale(mesh::add(get(a), get(b)), 0.5);
        let centres = [
            (tip, 22.0),
            (
                mid(
                    LandmarkName::EndocanthionRight,
                    LandmarkName::ExocanthionRight,
                ),
                18.0,
            ),
            (
                mid(
                    LandmarkName::EndocanthionLeft,
                    LandmarkName::ExocanthionLeft,
                ),
                18.0,
            ),
            (
                mid(LandmarkName::CheilionRight, LandmarkName::CheilionLeft),
                22.0,
            ),
        ];
        let regions = centres.map(|(c, r)| {
            (0..fine.p.len())
                .filter(|&i| mesh::dist(fine.p[i], c) < r)
                .collect()
        });
        Template {
            coarse: every(COARSE_POINTS),
            fine,
            tip,
            regions,
        }
    })
}

/// The scan side of the fit.
pub(super) struct Target<'a> {
    pub(super) tree: PointTree,
    pub(super) positions: &'a [[f64; 3]],
    pub(super) normals: &'a [[f64; 3]],
}

impl<'a> Target<'a> {
    /// The scan side of the fit over these vertices and unit normals.
    pub(super) fn new(positions: &'a [[f64; 3]], normals: &'a [[f64; 3]]) -> Self {
        Target {
            tree: PointTree::new(positions),
            positions,
            normals,
        }
    }
}

/// Every start's index with its score as it stands (the coarse points,
/// pairs within 10 mm), best first (ties to the earlier start).
pub(super) fn ranked(target: &Target, starts: &[Similarity]) -> Vec<(f64, usize)> {
    let tpl = template();
    let mut first: Vec<(f64, usize)> = starts
        .iter()
        .enumerate()
        .map(|(k, s)| (score(target, &tpl.coarse, s, 10.0), k))
        .collect();
    first.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    first
}

/// The coarse fit of a start: 6 rigid steps of the coarse points (pairs
/// within 30 mm), and its score there.
pub(super) fn coarse_fit(target: &Target, start: Similarity) -> (f64, Similarity) {
    let tpl = template();
    let p = icp(target, &tpl.coarse, start, 6, 30.0, false);
    (score(target, &tpl.coarse, &p, 30.0), p)
}

/// The fine fit of a coarse fit: 6 rigid steps of the fine points (pairs
/// within 20 mm), then 12 with the scale (within 15 mm), and its trimmed
/// RMS there.
pub(super) fn fine_fit(target: &Target, start: Similarity) -> (f64, Similarity) {
    let tpl = template();
    let reach = 15.0;
    let p = icp(target, &tpl.fine, start, 6, 20.0, false);
    let p = icp(target, &tpl.fine, p, 12, reach, true);
    (score(target, &tpl.fine, &p, reach), p)
}

/// The scan vertex paired with template point `p` (normal `n`) under
/// `pose`: the nearest within `reach` whose normal agrees
/// ([`MIN_NORMAL_COS`]), with the turned point and the squared distance.
pub(super) fn pair(
    target: &Target,
    pose: &Similarity,
    p: [f64; 3],
    n: [f64; 3],
    reach: f64,
) -> Option<([f64; 3], usize, f64)> {
    let q = mesh::add(mesh::scale(rotate(&pose.0, p), pose.2), pose.1);
    let (j, d2) = target.tree.nearest(q, reach)?;
    (mesh::dot(rotate(&pose.0, n), target.normals[j]) >= MIN_NORMAL_COS).then_some((q, j, d2))
}

/// The signed distance (mm) of template point `p` (normal `n`) under
/// `pose` to the tangent plane of its paired scan vertex ([`pair`]):
/// free of the scan's sampling density, unlike the distance to the
/// vertex. None without a pair.
pub(super) fn plane_distance(
    target: &Target,
    pose: &Similarity,
    p: [f64; 3],
    n: [f64; 3],
    reach: f64,
) -> Option<f64> {
    pair(target, pose, p, n, reach)
        .map(|(q, j, _)| mesh::dot(target.normals[j], mesh::sub(q, target.positions[j])))
}

/// The trimmed score (RMS, mm) of `pose` over the template `points`: each
/// point's distance to the tangent plane of its paired scan vertex, the
/// pair limited to `reach` (a point without a pair counts at `reach`).
pub(super) fn score(target: &Target, points: &Points, pose: &Similarity, reach: f64) -> f64 {
    let mut d2: Vec<f64> = points
        .p
        .iter()
        .zip(&points.n)
        .map(|(p, n)| plane_distance(target, pose, *p, *n, reach).map_or(reach * reach, |d| d * d))
        .collect();
    let keep = ((KEEP * d2.len() as f64) as usize).max(1);
    d2.sort_by(f64::total_cmp);
    (d2[..keep].iter().sum::<f64>() / keep as f64).sqrt()
}

/// The share of `points` whose pair under `pose` (within 10 mm, normals
/// agreeing) lies within [`FIT_TOL_MM`] of its scan vertex's tangent plane.
pub(super) fn share(target: &Target, points: &Points, pose: &Similarity) -> f64 {
    let hits = points
        .p
        .iter()
        .zip(&points.n)
        .filter(|(p, n)| {
            plane_distance(target, pose, **p, **n, 10.0).is_some_and(|d| d.abs() < FIT_TOL_MM)
        })
        .count();
    hits as f64 / points.p.len().max(1) as f64
}

/// `iters` steps of trimmed point-to-plane ICP from `pose` (a similarity
/// when `scaled`: the scale within [`MIN_SCALE`]..[`MAX_SCALE`]).
pub(super) fn icp(
    target: &Target,
    points: &Points,
    mut pose: Similarity,
    iters: usize,
    reach: f64,
    scaled: bool,
) -> Similarity {
    let keep = ((KEEP * points.p.len() as f64) as usize).max(1);
    let mut pairs: Vec<(f64, [f64; 3], usize)> = Vec::with_capacity(points.p.len());
    for _ in 0..iters {
        pairs.clear();
        for (p, n) in points.p.iter().zip(&points.n) {
            if let Some((q, j, d2)) = pair(target, &pose, *p, *n, reach) {
                pairs.push((d2, q, j));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
        pairs.truncate(keep);
        if pairs.len() < 12 {
            break;
        }
        let n = pairs.len() as f64;
        let mut c = [0.0; 3];
        for (_, q, _) in &pairs {
            c = mesh::add(c, mesh::scale(*q, 1.0 / n));
        }
        // Normal equations of Σ (n·(q - s) + ((q - c) × n)·w + n·τ
        // + σ n·(q - c))², σ (the scale's step) held at 0 unless `scaled`.
        let mut h = nalgebra::SMatrix::<f64, 7, 7>::zeros();
        let mut g = nalgebra::SVector::<f64, 7>::zeros();
        for (_, q, j) in &pairs {
            let s = target.positions[*j];
            let nn = target.normals[*j];
            let e = mesh::dot(nn, mesh::sub(*q, s));
            let d = mesh::sub(*q, c);
            let a = mesh::cross(d, nn);
            let sigma = if scaled { mesh::dot(nn, d) } else { 0.0 };
            let row = nalgebra::SVector::<f64, 7>::from_column_slice(&[
                a[0], a[1], a[2], nn[0], nn[1], nn[2], sigma,
            ]);
            h += row * row.transpose();
            g += row * e;
        }
        // A little damping keeps the sliding directions of a smooth patch
        // from running away.
        let damp = 1e-3 * h.trace() / 7.0 + 1e-9;
        for k in 0..7 {
            h[(k, k)] += damp;
        }
        let Some(x) = h.cholesky().map(|ch| ch.solve(&(-g))) else {
            break;
        };
        if x.iter().any(|v| !v.is_finite()) {
            break;
        }
        let dr = rodrigues([x[0], x[1], x[2]]);
        let tau = [x[3], x[4], x[5]];
        // The scale stays within MIN_SCALE..MAX_SCALE.
        let k = (pose.2 * (1.0 + x[6])).clamp(MIN_SCALE, MAX_SCALE) / pose.2;
        // q' = k dR (q - c) + c + τ.
        let r = compose(dr, pose.0);
        let t = mesh::add(
            mesh::add(mesh::scale(rotate(&dr, mesh::sub(pose.1, c)), k), c),
            tau,
        );
        pose = (r, t, pose.2 * k);
        if x.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            break;
        }
    }
    pose
}

/// The scan's vertices and normals the fit pairs with: a regular
/// subsample of at most [`SCAN_POINTS`].
pub(super) fn subsample(mesh: &Mesh, normals: &[[f64; 3]]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let stride = mesh.positions.len().div_ceil(SCAN_POINTS);
    (
        mesh.positions.iter().copied().step_by(stride).collect(),
        normals.iter().copied().step_by(stride).collect(),
    )
}

/// The mirror symmetry of the scan's face under the fit `pose`: the scan
/// vertices paired with the average face's points, mirrored about the
/// face's mid-sagittal plane (the template's x = 0 carried by `pose`), the
/// mirror refitted rigidly onto the scan (8 steps, pairs within 10 mm),
/// then the share of mirrored vertices within [`FIT_TOL_MM`] of the scan
/// (normals agreeing), leaving out those that fell off the scan's edge
/// (whose nearest vertex of the mesh lies on its boundary).
pub(super) fn symmetry(mesh: &Mesh, target: &Target, pose: &Similarity) -> f64 {
    let tpl = template();
    let mut js: Vec<usize> = tpl
        .fine
        .p
        .iter()
        .zip(&tpl.fine.n)
        .filter_map(|(p, n)| pair(target, pose, *p, *n, 10.0).map(|x| x.1))
        .collect();
    js.sort_unstable();
    js.dedup();
    if js.len() < 50 {
        return 0.0;
    }
    let back = transpose(pose.0);
    let mirror = |v: [f64; 3]| {
        let mut u = rotate(&back, v);
        u[0] = -u[0];
        rotate(&pose.0, u)
    };
    let mirrored = Points {
        p: js
            .iter()
            .map(|&j| mesh::add(mirror(mesh::sub(target.positions[j], pose.1)), pose.1))
            .collect(),
        n: js.iter().map(|&j| mirror(target.normals[j])).collect(),
    };
    let identity = (
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0; 3],
        1.0,
    );
    let fit = icp(target, &mirrored, identity, 8, 10.0, false);
    // A mirrored vertex with no scan vertex within 10 mm whose nearest
    // vertex of the whole mesh lies on its edge fell off the scan (into a
    // hole, or onto a side the scanner did not see): it is not counted. A
    // closed surface has no edge, so all of a blob's misses count.
    let mut rim: Option<(PointTree, Vec<bool>)> = None;
    let (mut seen, mut hits) = (0usize, 0usize);
    for (p, n) in mirrored.p.iter().zip(&mirrored.n) {
        let q = mesh::add(mesh::scale(rotate(&fit.0, *p), fit.2), fit.1);
        if target.tree.nearest(q, 10.0).is_none() {
            let (all, edge) = rim.get_or_insert_with(|| {
                let topo = crate::geometry::topology::EdgeTopology::new(
                    mesh.positions.len(),
                    &mesh.triangles,
                );
                (PointTree::new(&mesh.positions), topo.boundary_vertices())
            });
            if all
                .nearest(q, f64::INFINITY)
                .is_some_and(|(k, _)| edge.get(k).copied().unwrap_or(false))
            {
                continue;
            }
        }
        seen += 1;
        hits += plane_distance(target, &fit, *p, *n, 10.0).is_some_and(|d| d.abs() < FIT_TOL_MM)
            as usize;
    }
    if seen < 50 {
        return 0.0;
    }
    hits as f64 / seen as f64
}
