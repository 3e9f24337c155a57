//! Spike removal (thesis 5.2.1).
//!
//! A spike is a vertex a scanner threw toward the viewer (+y, the
//! canonical frame's front axis) by several mm, as laser scanners do in
//! the eyes. Every round, candidates are picked by one of two rules, each
//! candidate's front coordinate is replaced by the median of its 1-ring
//! neighbours' front coordinates (the other two coordinates are kept; all
//! candidates move at once, from the positions at the start of the round,
//! so the result does not depend on vertex order), and the rounds repeat
//! until no candidate is left or for `iterations` rounds (thesis: 5).
//!
//! **The local rule** ([`SpikeRule::Local`], the default; not the
//! thesis's). A vertex is a candidate when it stands above the median of
//! its 1-ring's front coordinates by more than
//! `max(min_height_mm, edge_factor × ℓ)`, where `ℓ` is the mesh's spacing
//! around it (the median over its neighbours of each one's median edge
//! length; a spike lengthens its own edges but only one of each
//! neighbour's): 1.5 mm and 1.5 `ℓ` by default. A clean surface stands
//! above its ring's median by about
//! `κ ℓ² / 2` (0.06 mm at a nose tip of 8 mm radius sampled at 1 mm, 1.6
//! mm at 5 mm sampling, which the `ℓ` term covers); scanner spikes stand
//! 3 to 15 mm. Where the surface runs nearly along the front axis (the
//! sides of a face), the ring's front coordinates spread over about one
//! spacing, which the `ℓ` term covers too; a sideways distance instead of
//! the spacing there moved clean vertices of 8,000-vertex scans
//! (`docs/spikes.md`). The test is in mm and in the mesh's own spacing, so
//! it holds at any density, unlike a band of the curvature's
//! distribution.
//! A boundary vertex's ring is one-sided, so there the reference is not
//! the ring's median but the plane fitted to the ring (front coordinate
//! over left-right and up), which continues a slope out to the rim (the
//! front edge under a chin seen from the front stands far above its
//! neighbours' median, and on their plane); a boundary candidate moves
//! onto that plane.
//!
//! **The curvature rule** ([`SpikeRule::Curvature`], the thesis's):
//! candidates are the vertices whose curvature lies beyond
//! `mean ± sigmas × standard deviation` of the curvature over the mesh
//! (thesis: 2 standard deviations), and the rounds stop when fewer than
//! `min_candidates` remain (thesis: 100). Two things make it fragile, and
//! are why it is no longer the default (measured in `docs/spikes.md`):
//! - the band is a share of the vertices, not a height: on a 30,000-vertex
//!   scan the spikes themselves widen the band until fewer than 100
//!   vertices lie outside it, and the first round already stops (half of
//!   the Surrey recipe's scans had no vertex moved);
//! - on a clean surface the band always holds the tails of the curvature
//!   distribution, so the most curved clean vertices are median-filtered
//!   every round (on a 65,000-vertex face the candidate count stays far
//!   above 100 and all `iterations` rounds run).
//!
//! Which curvature: the thesis says "curvature" here and uses the Gaussian
//! curvature `K = k1 k2` throughout its preprocessing ("we used the
//! Gaussian curvature", 3.2.2), so [`SpikeCurvature::Gaussian`] is the
//! curvature rule's default (mean curvature is available), from
//! [`super::curvature`] with **area-weighted** normals by default. Max's
//! weights, the default for the features, scale a face by
//! `1 / (|e1|² |e2|²)`, so the long, steep edges of a spike hardly enter
//! the normals and the normal-difference estimator hardly sees it: on a
//! synthetic scan with eye spikes of 3 to 8 mm, the spikes' Gaussian
//! curvature lies 8 to 20 standard deviations out with area weights and
//! within about one (one exception) with Max's.
//!
//! Two switches, both on by default:
//! - `toward_viewer`: only candidates that stand out toward the viewer
//!   (front coordinate above their neighbours' median) move. The thesis
//!   looks for "the spikes whose deviations are towards the viewer"; this
//!   spares the concave side of curved regions.
//! - `skip_boundary`: the curvature rule leaves boundary vertices out
//!   (statistics and candidates): there its estimate is one-sided, and on
//!   ragged scan borders it reaches hundreds of times the face's typical
//!   curvature, so those few vertices would set the standard deviation and
//!   hide the spikes. The local rule applies its boundary test instead;
//!   with `skip_boundary = false` it treats boundary vertices as interior
//!   ones. The thesis does not discuss borders.
//!
//! In the build, spike removal runs **before** smoothing (the thesis
//! smooths first): Taubin smoothing spreads a one-vertex spike over its
//! rings into a low bump that neither rule tells from the face (see
//! `crate::pipeline`).
//!
//! The median of an even number of neighbours is the mean of the two
//! middle ones. For the curvature rule, vertices without a curvature
//! estimate (isolated, or only in degenerate triangles) are never
//! candidates and do not enter the statistics; for the local rule, a
//! vertex needs at least three neighbours.

use super::curvature::principal_curvatures;
use super::normals::{orient, vertex_normals, NormalParams, NormalWeighting, Orientation};
use super::topology::EdgeTopology;
use crate::limits;
use crate::mesh::Mesh;
use serde::{Deserialize, Serialize};

/// The front axis of the canonical frame (+y, toward the viewer).
pub const FRONT_AXIS: usize = 1;

/// The curvature whose outliers are spike candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpikeCurvature {
    /// Gaussian curvature `k1 k2` (the thesis's curvature).
    #[default]
    Gaussian,
    /// Mean curvature `(k1 + k2) / 2`.
    Mean,
}

/// Which test picks the spike candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpikeRule {
    /// A vertex that stands above the median of its 1-ring's front
    /// coordinates by more than `max(min_height_mm, edge_factor × ℓ)`,
    /// where `ℓ` is the mesh's spacing around it. See the module
    /// documentation.
    #[default]
    Local,
    /// The thesis's global curvature band, `mean ± sigmas × std`.
    Curvature,
}

/// Spike-removal settings (`despike` in the recipe).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DespikeParams {
    /// The candidate test (default `local`).
    pub rule: SpikeRule,
    /// Local rule: the least height (mm) above the ring's median front
    /// coordinate that makes a candidate (default 1.5).
    pub min_height_mm: f64,
    /// Local rule: a candidate also stands higher than this many times
    /// the mesh's spacing around it (default 1.5).
    pub edge_factor: f64,
    /// Curvature rule: the curvature tested (default `gaussian`).
    pub curvature: SpikeCurvature,
    /// Curvature rule: candidates lie beyond `mean ± sigmas × std`
    /// (thesis: 2).
    pub sigmas: f64,
    /// Curvature rule: stop when fewer candidates remain (thesis: 100).
    /// The local rule stops when none is left.
    pub min_candidates: usize,
    /// Most rounds (thesis: 5; 0 disables).
    pub iterations: usize,
    /// Curvature rule: leave boundary vertices out of the statistics and
    /// the candidates; local rule: test them by the boundary test, not as
    /// interior vertices (default true).
    pub skip_boundary: bool,
    /// Move only candidates that stand out toward the viewer (front
    /// coordinate above their neighbours' median), the spikes the thesis
    /// targets (default true).
    pub toward_viewer: bool,
    /// Curvature rule: normals for the curvature (default:
    /// area-weighted, outward; see the module documentation).
    pub normals: NormalParams,
}

impl Default for DespikeParams {
    fn default() -> Self {
        DespikeParams {
            rule: SpikeRule::Local,
            min_height_mm: 1.5,
            edge_factor: 1.5,
            curvature: SpikeCurvature::Gaussian,
            sigmas: 2.0,
            min_candidates: 100,
            iterations: 5,
            skip_boundary: true,
            toward_viewer: true,
            normals: NormalParams {
                weighting: NormalWeighting::Area,
                orientation: Orientation::Outward,
            },
        }
    }
}

impl DespikeParams {
    /// The bounds of `[despike]` ([`crate::limits`]).
    pub fn check_bounds(&self) -> crate::Result<()> {
        limits::count(
            "despike.iterations",
            self.iterations as u64,
            0,
            limits::DESPIKE_ITERATIONS,
        )?;
        limits::count(
            "despike.min_candidates",
            self.min_candidates as u64,
            0,
            limits::DESPIKE_MIN_CANDIDATES,
        )
    }

    /// Checks the parameters; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.sigmas > 0.0 && self.sigmas.is_finite()) {
            return Err(crate::Error::setting(
                "despike",
                format!("despike.sigmas must be positive, not {}", self.sigmas),
            ));
        }
        if !(self.min_height_mm > 0.0 && self.min_height_mm.is_finite()) {
            return Err(crate::Error::setting(
                "despike",
                format!(
                    "despike.min_height_mm must be positive, not {}",
                    self.min_height_mm
                ),
            ));
        }
        if !(self.edge_factor >= 0.0 && self.edge_factor.is_finite()) {
            return Err(crate::Error::setting(
                "despike",
                format!(
                    "despike.edge_factor must be at least 0, not {}",
                    self.edge_factor
                ),
            ));
        }
        if self.iterations > 1000 {
            return Err(crate::Error::setting(
                "despike",
                format!(
                    "despike.iterations must be at most 1000, not {}",
                    self.iterations
                ),
            ));
        }
        Ok(())
    }
}

/// One round of spike removal.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DespikeRound {
    /// Candidates found.
    pub candidates: usize,
    /// Candidates whose front coordinate changed (by more than rounding).
    pub moved: usize,
    /// Curvature rule: the candidate band `[lo, hi]` of the curvature
    /// (mean ± sigmas std); local rule: the smallest and largest height
    /// threshold (mm) a candidate passed.
    pub band: [f64; 2],
    /// Largest front-axis change in this round.
    pub max_shift: f64,
}

/// Why spike removal stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DespikeStop {
    /// Fewer than `min_candidates` candidates remained (curvature rule),
    /// or none (local rule).
    FewCandidates,
    /// `iterations` rounds ran.
    Iterations,
}

/// What spike removal did to one face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DespikeReport {
    /// The rounds that moved vertices, in order.
    pub rounds: Vec<DespikeRound>,
    /// Why it stopped.
    pub stop: DespikeStop,
    /// Distinct vertices whose front coordinate changed overall.
    pub moved_vertices: usize,
    /// Largest overall front-axis displacement (input units, mm in the pipeline).
    pub max_displacement: f64,
    /// Mean overall displacement of the moved vertices.
    pub mean_displacement: f64,
}

/// Removes spikes from `mesh` in place (front coordinates only).
pub fn despike(mesh: &mut Mesh, params: &DespikeParams) -> DespikeReport {
    let n = mesh.n_vertices();
    let original: Vec<f64> = mesh.positions.iter().map(|p| p[FRONT_AXIS]).collect();
    let topo = EdgeTopology::new(n, &mesh.triangles);
    // Only the curvature rule reads normals.
    let tris = match params.rule {
        SpikeRule::Curvature => {
            orient(
                &mesh.positions,
                &mesh.triangles,
                &topo,
                params.normals.orientation,
            )
            .0
        }
        SpikeRule::Local => Vec::new(),
    };
    let (ring_off, ring) = topo.vertex_rings(false);
    let boundary = if params.skip_boundary {
        topo.boundary_vertices()
    } else {
        vec![false; n]
    };
    // Changes below a billionth of the mean edge length are rounding (the
    // median of a flat ring differs from the centre in the last bits) and
    // are not applied.
    let edges = topo.edges();
    let mean_edge = if edges.is_empty() {
        0.0
    } else {
        edges
            .iter()
            .map(|e| {
                crate::mesh::dist(mesh.positions[e[0] as usize], mesh.positions[e[1] as usize])
            })
            .sum::<f64>()
            / edges.len() as f64
    };
    let tiny = 1e-9 * mean_edge;
    let mut rounds = Vec::new();
    let mut stop = DespikeStop::Iterations;
    let mut scratch: Vec<f64> = Vec::new();
    for _ in 0..params.iterations {
        let (candidates, updates, band) = match params.rule {
            SpikeRule::Local => {
                let (candidates, updates, band) = local_candidates(
                    &mesh.positions,
                    &ring_off,
                    &ring,
                    &boundary,
                    params,
                    tiny,
                    &mut scratch,
                );
                if candidates == 0 {
                    stop = DespikeStop::FewCandidates;
                    break;
                }
                (candidates, updates, band)
            }
            SpikeRule::Curvature => {
                let Some((candidates, band)) =
                    curvature_candidates(&mesh.positions, &tris, &boundary, params)
                else {
                    stop = DespikeStop::FewCandidates;
                    break;
                };
                if candidates.len() < params.min_candidates {
                    stop = DespikeStop::FewCandidates;
                    break;
                }
                let mut updates = Vec::with_capacity(candidates.len());
                for &v in &candidates {
                    let nb = &ring[ring_off[v] as usize..ring_off[v + 1] as usize];
                    if nb.is_empty() {
                        continue;
                    }
                    let y = front_median(&mesh.positions, nb, &mut scratch);
                    let d = mesh.positions[v][FRONT_AXIS] - y;
                    if !(d.abs() > tiny) || (params.toward_viewer && d < 0.0) {
                        continue;
                    }
                    updates.push((v, y));
                }
                (candidates.len(), updates, band)
            }
        };
        let mut round = DespikeRound {
            candidates,
            band,
            ..DespikeRound::default()
        };
        for (v, y) in updates {
            let old = mesh.positions[v][FRONT_AXIS];
            round.moved += 1;
            round.max_shift = round.max_shift.max((y - old).abs());
            mesh.positions[v][FRONT_AXIS] = y;
        }
        rounds.push(round);
    }
    let mut moved = 0;
    let mut max_d: f64 = 0.0;
    let mut sum_d = 0.0;
    for (p, y0) in mesh.positions.iter().zip(&original) {
        let d = (p[FRONT_AXIS] - y0).abs();
        if d > 0.0 {
            moved += 1;
            max_d = max_d.max(d);
            sum_d += d;
        }
    }
    DespikeReport {
        rounds,
        stop,
        moved_vertices: moved,
        max_displacement: max_d,
        mean_displacement: if moved > 0 { sum_d / moved as f64 } else { 0.0 },
    }
}

/// The curvature rule's candidates: the vertices beyond `mean ± sigmas ×
/// std` of the curvature, and that band; `None` when no vertex has a
/// curvature estimate.
fn curvature_candidates(
    positions: &[[f64; 3]],
    tris: &[[u32; 3]],
    boundary: &[bool],
    params: &DespikeParams,
) -> Option<(Vec<usize>, [f64; 2])> {
    let n = positions.len();
    let normals = vertex_normals(positions, tris, params.normals.weighting);
    let curv = principal_curvatures(positions, tris, &normals.normals);
    let value: Vec<Option<f64>> = (0..n)
        .map(|v| {
            (curv.dir1[v] != [0.0; 3] && !boundary[v]).then(|| match params.curvature {
                SpikeCurvature::Gaussian => curv.k1[v] * curv.k2[v],
                SpikeCurvature::Mean => 0.5 * (curv.k1[v] + curv.k2[v]),
            })
        })
        .collect();
    let (count, sum) = value
        .iter()
        .flatten()
        .fold((0usize, 0.0f64), |(c, s), &x| (c + 1, s + x));
    if count == 0 {
        return None;
    }
    let mean = sum / count as f64;
    let var = value
        .iter()
        .flatten()
        .map(|&x| (x - mean) * (x - mean))
        .sum::<f64>()
        / count as f64;
    let half = params.sigmas * var.sqrt();
    let band = [mean - half, mean + half];
    let candidates = (0..n)
        .filter(|&v| matches!(value[v], Some(x) if x < band[0] || x > band[1]))
        .collect();
    Some((candidates, band))
}

/// The front coordinate at `p`'s sideways position of the least-squares
/// plane `front = a + b·(x - p.x) + c·(z - p.z)` through the neighbours
/// `nb` (that is, `a`); `None` when they are fewer than three or lie
/// nearly on a line sideways.
fn plane_prediction(positions: &[[f64; 3]], nb: &[u32], p: [f64; 3]) -> Option<f64> {
    if nb.len() < 3 {
        return None;
    }
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut r = nalgebra::Vector3::<f64>::zeros();
    let mut spread = 0.0;
    for &u in nb {
        let q = positions[u as usize];
        let row = nalgebra::Vector3::new(1.0, q[0] - p[0], q[2] - p[2]);
        m += row * row.transpose();
        r += row * q[FRONT_AXIS];
        spread += row[1] * row[1] + row[2] * row[2];
    }
    // The sideways scatter's smaller principal value against the points'
    // mean squared sideways distance from p: below 1 % they lie nearly on
    // a line and the plane tilts freely about it.
    let n = nb.len() as f64;
    let (mx, mz) = (m[(0, 1)] / n, m[(0, 2)] / n);
    let cov = nalgebra::Matrix2::new(
        m[(1, 1)] / n - mx * mx,
        m[(1, 2)] / n - mx * mz,
        m[(1, 2)] / n - mx * mz,
        m[(2, 2)] / n - mz * mz,
    );
    let ev = cov.symmetric_eigenvalues();
    if !(ev.min() > 0.01 * (spread / n)) {
        return None;
    }
    let c = m.cholesky()?.solve(&r);
    c.iter().all(|x| x.is_finite()).then_some(c[0])
}

/// The median of the front coordinates of the vertices `nb` (`scratch` is
/// working space).
fn front_median(positions: &[[f64; 3]], nb: &[u32], scratch: &mut Vec<f64>) -> f64 {
    scratch.clear();
    scratch.extend(nb.iter().map(|&u| positions[u as usize][FRONT_AXIS]));
    crate::stats::median(scratch)
}

/// The local rule's candidates: the count, each candidate's new front
/// coordinate (its 1-ring's median), and the smallest and largest height
/// threshold applied. A vertex needs at least three neighbours.
#[allow(clippy::type_complexity)]
fn local_candidates(
    positions: &[[f64; 3]],
    ring_off: &[u32],
    ring: &[u32],
    boundary: &[bool],
    params: &DespikeParams,
    tiny: f64,
    scratch: &mut Vec<f64>,
) -> (usize, Vec<(usize, f64)>, [f64; 2]) {
    let ring_of = |v: usize| &ring[ring_off[v] as usize..ring_off[v + 1] as usize];
    let mut updates = Vec::new();
    let mut band = [f64::INFINITY, f64::NEG_INFINITY];
    // Each vertex's median edge length: the mesh's spacing around it. A
    // spike lengthens its own edges, but only one of each neighbour's.
    let spacing: Vec<f64> = (0..positions.len())
        .map(|v| {
            scratch.clear();
            scratch.extend(
                ring_of(v)
                    .iter()
                    .map(|&u| crate::mesh::dist(positions[v], positions[u as usize])),
            );
            if scratch.is_empty() {
                0.0
            } else {
                crate::stats::median(scratch)
            }
        })
        .collect();
    for (v, p) in positions.iter().enumerate() {
        let nb = ring_of(v);
        if nb.len() < 3 {
            continue;
        }
        let (d, target) = if boundary[v] {
            // A boundary vertex's ring is one-sided, so its median stands
            // for the surface beside it only where that is level: the
            // vertex is measured against the plane fitted to its
            // neighbours instead (front coordinate over left-right and
            // up), which continues a slope to the rim (the front edge
            // under a chin seen from the front, say).
            match plane_prediction(positions, nb, *p) {
                Some(t) => (p[FRONT_AXIS] - t, t),
                None => continue,
            }
        } else {
            let y = front_median(positions, nb, scratch);
            (p[FRONT_AXIS] - y, y)
        };
        if !(d.abs() > tiny) || (params.toward_viewer && d < 0.0) {
            continue;
        }
        if d.abs() <= params.min_height_mm {
            continue;
        }
        scratch.clear();
        scratch.extend(nb.iter().map(|&u| spacing[u as usize]));
        let side = crate::stats::median(scratch);
        let threshold = params.min_height_mm.max(params.edge_factor * side);
        if d.abs() > threshold {
            band[0] = band[0].min(threshold);
            band[1] = band[1].max(threshold);
            updates.push((v, target));
        }
    }
    if updates.is_empty() {
        band = [0.0, 0.0];
    }
    (updates.len(), updates, band)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_moves_without_candidates_or_rounds() {
        let mut m = crate::geometry::primitives::height_field(30, 30, 10.0, |_, _| 5.0);
        let before = m.clone();
        let r = despike(&mut m, &DespikeParams::default());
        assert_eq!(m, before);
        assert_eq!(r.moved_vertices, 0);
        let off = DespikeParams {
            iterations: 0,
            ..Default::default()
        };
        let r = despike(&mut m, &off);
        assert_eq!(r.stop, DespikeStop::Iterations);
        assert!(r.rounds.is_empty());
        assert!(DespikeParams {
            sigmas: -1.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err()
        .to_string()
        .contains("despike.sigmas"));
    }
}
