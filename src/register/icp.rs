//! Normal-ray ICP (thesis 5.2) and the coarse-to-fine spline refit.
//!
//! Each iteration casts a line through every reference vertex along its
//! current normal, both ways, onto the scan; the vertex moves a fraction
//! `alpha` of the way to the hit (thesis: alpha 0.2, 5 iterations), and
//! normals are recomputed before the next iteration. A hit is refused when
//! it lies beyond `max_distance_mm`, when the scan's normal there differs
//! from the vertex normal by more than `max_normal_angle_deg`, or (with
//! `exclude_border`) when it lands on a triangle touching the scan's
//! boundary. A refused or missing hit falls back to the closest surface
//! point (gated the same way) or leaves the vertex where it is
//! ([`Fallback`]). Optionally the displacement field is smoothed over the
//! reference mesh before it is applied (`smooth_passes`): each pass
//! replaces a vertex's displacement by the mean over itself and its 1-ring,
//! and a vertex without a target takes its neighbours' mean, so vertices
//! beyond the scan follow their neighbours instead of being dragged.
//!
//! [`refit_tps`] is the stage that precedes the ray ICP in the default
//! preset: the spline itself is refitted, round by round with a
//! decreasing smoothing weight, through the landmarks (weighted) and the
//! gated closest-point matches of a few hundred well-spread reference
//! samples.

use crate::error::Result;
use crate::geometry::spatial::{SurfaceHit, SurfaceIndex};
use crate::geometry::tps::{PolyPart, Tps};
use crate::mesh::{self, Adjacency};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What a vertex does when its ray finds no acceptable hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fallback {
    /// Use the closest surface point (subject to the same gates).
    Nearest,
    /// Stay put (or follow neighbours when the field is smoothed).
    Stay,
}

/// Parameters of the normal-ray ICP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IcpParams {
    /// Number of iterations (thesis: 5).
    pub iterations: u32,
    /// Fraction of the way to the hit moved per iteration (thesis: 0.2).
    pub alpha: f64,
    /// Hits farther than this (mm) are refused.
    pub max_distance_mm: f64,
    /// Hits whose surface normal differs by more than this are refused (degrees; 180 = off).
    pub max_normal_angle_deg: f64,
    /// Refuse hits on triangles touching the scan's boundary.
    pub exclude_border: bool,
    /// What a vertex without an acceptable ray hit does.
    pub fallback: Fallback,
    /// Smoothing passes over the displacement field per iteration (0 = thesis).
    pub smooth_passes: u32,
}

/// Parameters of the coarse-to-fine spline refit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefitParams {
    /// Rounds (0 disables the refit).
    pub rounds: u32,
    /// Polynomial part of the refitted spline.
    pub poly: PolyPart,
    /// Number of reference samples (farthest-point sampling).
    pub samples: usize,
    /// Smoothing weight of the first round (mm).
    pub lambda_start: f64,
    /// Smoothing weight of the last round (mm); rounds in between are geometric.
    pub lambda_end: f64,
    /// Weight of a landmark relative to a sample.
    pub landmark_weight: f64,
    /// Matches farther than this (mm) are refused.
    pub max_distance_mm: f64,
    /// Matches whose normals differ by more than this are refused (degrees).
    pub max_normal_angle_deg: f64,
}

/// Per-iteration counts of how vertices found their targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RayCounts {
    /// Accepted ray hits.
    pub ray_hits: u32,
    /// Rays that found no surface within the maximum distance.
    pub misses: u32,
    /// Ray hits refused for normal disagreement or the scan border.
    pub refused: u32,
    /// Vertices that used the closest-point fallback.
    pub nearest: u32,
    /// Vertices left without a target (moved only by smoothing, if at all).
    pub stayed: u32,
}

impl RayCounts {
    /// Element-wise sum.
    pub fn add(&mut self, o: &RayCounts) {
        self.ray_hits += o.ray_hits;
        self.misses += o.misses;
        self.refused += o.refused;
        self.nearest += o.nearest;
        self.stayed += o.stayed;
    }
}

enum Outcome {
    Ray([f64; 3]),
    Nearest([f64; 3], bool, bool),
    None(bool, bool),
}

fn acceptable(
    hit: &SurfaceHit,
    n: [f64; 3],
    cos_max: f64,
    border: bool,
    idx: &SurfaceIndex,
) -> bool {
    mesh::dot(hit.normal, n) >= cos_max && !(border && idx.on_border(hit.triangle))
}

/// One normal-ray ICP iteration: moves `positions` (the reference's
/// vertices under `triangles`) toward the scan and returns the counts.
pub fn icp_step(
    positions: &mut [[f64; 3]],
    triangles: &[[u32; 3]],
    adj: &Adjacency,
    scan: &SurfaceIndex,
    p: &IcpParams,
) -> RayCounts {
    let normals = mesh::vertex_normals(positions, triangles);
    let cos_max = p.max_normal_angle_deg.to_radians().cos();
    let max_d = p.max_distance_mm;
    let outcomes: Vec<Outcome> = positions
        .par_iter()
        .zip(normals.par_iter())
        .map(|(&x, &n)| {
            if mesh::norm(n) == 0.0 {
                return Outcome::None(true, false);
            }
            let (missed, refused) = match scan.ray_both_ways(x, n, max_d) {
                Some(h) if acceptable(&h, n, cos_max, p.exclude_border, scan) => {
                    return Outcome::Ray(h.point)
                }
                Some(_) => (false, true),
                None => (true, false),
            };
            if p.fallback == Fallback::Nearest {
                let c = scan.closest(x);
                if c.t <= max_d && acceptable(&c, n, cos_max, p.exclude_border, scan) {
                    return Outcome::Nearest(c.point, missed, refused);
                }
            }
            Outcome::None(missed, refused)
        })
        .collect();
    let mut counts = RayCounts::default();
    let mut disp = vec![[0.0f64; 3]; positions.len()];
    let mut has = vec![false; positions.len()];
    for (i, o) in outcomes.iter().enumerate() {
        let target = match *o {
            Outcome::Ray(t) => {
                counts.ray_hits += 1;
                Some(t)
            }
            Outcome::Nearest(t, m, r) => {
                counts.nearest += 1;
                counts.misses += m as u32;
                counts.refused += r as u32;
                Some(t)
            }
            Outcome::None(m, r) => {
                counts.stayed += 1;
                counts.misses += m as u32;
                counts.refused += r as u32;
                None
            }
        };
        if let Some(t) = target {
            disp[i] = mesh::scale(mesh::sub(t, positions[i]), p.alpha);
            has[i] = true;
        }
    }
    for _ in 0..p.smooth_passes {
        smooth_field(&mut disp, &mut has, adj);
    }
    for ((x, d), h) in positions.iter_mut().zip(&disp).zip(&has) {
        if *h {
            *x = mesh::add(*x, *d);
        }
    }
    counts
}

/// One pass of neighbour averaging over a partially defined vector field.
pub fn smooth_field(field: &mut Vec<[f64; 3]>, has: &mut Vec<bool>, adj: &Adjacency) {
    let mut out = vec![[0.0f64; 3]; field.len()];
    let mut out_has = vec![false; field.len()];
    for i in 0..field.len() {
        let mut s = [0.0; 3];
        let mut c = 0u32;
        for j in std::iter::once(i as u32).chain(adj.neighbours(i).iter().copied()) {
            if has[j as usize] {
                s = mesh::add(s, field[j as usize]);
                c += 1;
            }
        }
        if c > 0 {
            out[i] = mesh::scale(s, 1.0 / c as f64);
            out_has[i] = true;
        }
    }
    *field = out;
    *has = out_has;
}

/// Farthest-point sampling of `k` vertices, starting from the vertex
/// closest to the centroid; deterministic.
pub fn farthest_point_samples(positions: &[[f64; 3]], k: usize) -> Vec<u32> {
    let n = positions.len();
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let mut c = [0.0; 3];
    for p in positions {
        c = mesh::add(c, *p);
    }
    c = mesh::scale(c, 1.0 / n as f64);
    let first = (0..n)
        .min_by(|&a, &b| mesh::dist(positions[a], c).total_cmp(&mesh::dist(positions[b], c)))
        .unwrap_or(0);
    let mut out = vec![first as u32];
    let mut d: Vec<f64> = positions
        .iter()
        .map(|p| mesh::dist(*p, positions[first]))
        .collect();
    while out.len() < k.min(n) {
        let (far, _) =
            d.iter().enumerate().fold(
                (0usize, -1.0f64),
                |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
            );
        out.push(far as u32);
        let pf = positions[far];
        for (di, p) in d.iter_mut().zip(positions) {
            *di = di.min(mesh::dist(*p, pf));
        }
    }
    out
}

/// Maps `p` and its unit normal `n` through `tps`. The normal is carried
/// by the spline's Jacobian `J` at `p` (the cofactor of `J` applied to
/// `n`, which is `J t1 x J t2` for any tangents with `t1 x t2 = n`), so one
/// evaluation of the spline gives both. It used to be the cross product
/// of two warped tangent steps of 0.5 mm, three evaluations; at a point
/// that is itself a centre of the spline those steps also picked up the
/// centre's cone, which the Jacobian leaves out (docs/benchmarks.md).
pub fn warp_with_normal(tps: &Tps, p: [f64; 3], n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let (x, j) = tps.apply_with_jacobian(p);
    let col = |m: usize| [j[0][m], j[1][m], j[2][m]];
    let (c0, c1, c2) = (col(0), col(1), col(2));
    let w = mesh::add(
        mesh::add(
            mesh::scale(mesh::cross(c1, c2), n[0]),
            mesh::scale(mesh::cross(c2, c0), n[1]),
        ),
        mesh::scale(mesh::cross(c0, c1), n[2]),
    );
    let l = mesh::norm(w);
    (x, if l > 0.0 { mesh::scale(w, 1.0 / l) } else { n })
}

/// The result of a spline refit.
pub struct Refit {
    /// The final spline (reference space to scan space).
    pub tps: Tps,
    /// Accepted matches in each round.
    pub matches: Vec<u32>,
}

/// Refits the spline from `reference` positions to the scan, round by round
/// (see the module documentation). `samples` are reference vertex indices,
/// `sample_normals` the reference's normals at them, `lm_src`/`lm_dst` the
/// shared landmarks and `initial` the landmark-only spline.
#[allow(clippy::too_many_arguments)]
pub fn refit_tps(
    reference: &[[f64; 3]],
    triangles: &[[u32; 3]],
    samples: &[u32],
    lm_src: &[[f64; 3]],
    lm_dst: &[[f64; 3]],
    initial: Tps,
    scan: &SurfaceIndex,
    p: &RefitParams,
) -> Result<Refit> {
    let mut tps = initial;
    let mut matches = Vec::new();
    let ref_normals = mesh::vertex_normals(reference, triangles);
    let cos_max = p.max_normal_angle_deg.to_radians().cos();
    let mut before: Vec<([f64; 3], f64)> = Vec::with_capacity(samples.len());
    for round in 0..p.rounds {
        let lambda = if p.rounds <= 1 {
            p.lambda_end
        } else {
            let f = round as f64 / (p.rounds - 1) as f64;
            p.lambda_start * (p.lambda_end / p.lambda_start).powf(f)
        };
        // Each sample's warped position and distance of the round before
        // bound its closest-point search (the answer is the same).
        let found: Vec<(Option<[f64; 3]>, [f64; 3], f64)> = samples
            .par_iter()
            .enumerate()
            .map(|(i, &s)| {
                let p0 = reference[s as usize];
                let (x, n) = warp_with_normal(&tps, p0, ref_normals[s as usize]);
                let c = match before.get(i) {
                    Some(&(y, t)) => scan.closest_within(x, t + mesh::dist(x, y)),
                    None => scan.closest(x),
                };
                let ok = c.t <= p.max_distance_mm
                    && mesh::dot(c.normal, n) >= cos_max
                    && !scan.on_border(c.triangle);
                (ok.then_some(c.point), x, c.t)
            })
            .collect();
        let mut src: Vec<[f64; 3]> = lm_src.to_vec();
        let mut dst: Vec<[f64; 3]> = lm_dst.to_vec();
        let mut w: Vec<f64> = vec![p.landmark_weight; lm_src.len()];
        let mut accepted = 0;
        before.clear();
        for (&s, (target, x, t)) in samples.iter().zip(found) {
            before.push((x, t));
            if let Some(b) = target {
                src.push(reference[s as usize]);
                dst.push(b);
                w.push(1.0);
                accepted += 1;
            }
        }
        matches.push(accepted);
        tps = Tps::fit(&src, &dst, Some(&w), lambda, p.poly)?;
    }
    Ok(Refit { tps, matches })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_affine_spline_carries_normals_by_its_inverse_transpose() {
        // A plane with normal n maps under x -> A x + c to a plane with
        // normal A^-T n: the exact answer for the warped normal.
        let a = [[1.2, 0.3, 0.0], [-0.2, 0.8, 0.1], [0.05, 0.0, 1.5]];
        let src: Vec<[f64; 3]> = vec![
            [0., 0., 0.],
            [10., 1., 0.],
            [0., 12., 2.],
            [1., 2., 9.],
            [7., 8., 3.],
        ];
        let dst: Vec<[f64; 3]> = src
            .iter()
            .map(|&p| crate::geometry::tps::apply_linear(&(a, [1.0, 2.0, 3.0]), p))
            .collect();
        let tps = Tps::fit(&src, &dst, None, 0.0, PolyPart::Affine).unwrap();
        let m = nalgebra::Matrix3::from_fn(|i, k| a[i][k]);
        let inv_t = m.try_inverse().unwrap().transpose();
        for (p, n) in [
            ([3.0, 4.0, 5.0], [0.0, 0.0, 1.0]),
            ([7., 8., 3.], [0.6, 0.0, 0.8]),
            ([-2.0, 1.0, 0.5], [0.0, -1.0, 0.0]),
        ] {
            let (x, w) = warp_with_normal(&tps, p, n);
            assert!(mesh::dist(x, tps.apply(p)) == 0.0);
            let e = inv_t * nalgebra::Vector3::new(n[0], n[1], n[2]);
            let e = e / e.norm();
            for k in 0..3 {
                assert!((w[k] - e[k]).abs() < 1e-9, "{w:?} against {e:?}");
            }
        }
    }
}
