//! Spike removal (thesis 5.2.1).
//!
//! The thesis's iteration, on the canonical frame's front axis (+y,
//! toward the viewer), where the eye spikes of laser scans point:
//!
//! 1. candidates are the vertices whose curvature lies beyond
//!    `mean ± sigmas × standard deviation` of the curvature over the mesh
//!    (thesis: 2 standard deviations);
//! 2. each candidate's front coordinate is replaced by the median of its
//!    1-ring neighbours' front coordinates (the other two coordinates are
//!    kept); all candidates move at once, from the positions at the start
//!    of the round, so the result does not depend on vertex order;
//! 3. curvature is recomputed;
//! 4. this repeats until fewer than `min_candidates` candidates remain
//!    (thesis: 100) or for `iterations` rounds (thesis: 5).
//!
//! Which curvature: the thesis says "curvature" here and uses the Gaussian
//! curvature `K = k1 k2` throughout its preprocessing ("we used the
//! Gaussian curvature", 3.2.2), so [`SpikeCurvature::Gaussian`] is the
//! default (mean curvature is available), from [`super::curvature`] with
//! **area-weighted** normals by default. Max's weights, the default for
//! the features, scale a face by `1 / (|e1|² |e2|²)`, so the long, steep
//! edges of a spike hardly enter the normals and the normal-difference
//! estimator hardly sees it: on a synthetic scan with eye spikes of 3 to 8
//! mm, the spikes' Gaussian curvature lies 8 to 20 standard deviations out
//! with area weights and within about one (one exception) with Max's.
//!
//! Two refinements, both on by default and both switchable:
//! - `toward_viewer`: only candidates that stand out toward the viewer
//!   (front coordinate above their neighbours' median) move. The thesis
//!   looks for "the spikes whose deviations are towards the viewer"; this
//!   spares the concave side of curved regions.
//! - `skip_boundary`: boundary vertices take no part (statistics or
//!   candidates). There the estimate is one-sided, and on ragged scan
//!   borders (a vertex in a single triangle, say) it reaches hundreds of
//!   times the face's typical curvature, so those few vertices would set
//!   the standard deviation and hide the spikes. The thesis does not
//!   discuss borders.
//!
//! What the rule does to clean surface: the band `mean ± 2 std` always
//! holds the tails of the curvature distribution, a few percent of the
//! vertices, so on a curved surface the most curved clean vertices are
//! median-filtered along the front axis too, every round, and on a face
//! of 65,000 vertices the candidate count stays far above 100 (the
//! iteration stops after `iterations` rounds). The report counts every
//! moved vertex; on a flat patch nothing but the spikes moves.
//!
//! The median of an even number of neighbours is the mean of the two
//! middle ones. Vertices without a curvature estimate (isolated, or only in
//! degenerate triangles) are never candidates and do not enter the
//! statistics.

use super::curvature::principal_curvatures;
use super::normals::{orient, vertex_normals, NormalParams, NormalWeighting, Orientation};
use super::topology::EdgeTopology;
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

/// Spike-removal settings (`despike` in the recipe).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DespikeParams {
    /// Curvature of the candidate test (default `gaussian`).
    pub curvature: SpikeCurvature,
    /// Candidates lie beyond `mean ± sigmas × std` (thesis: 2).
    pub sigmas: f64,
    /// Stop when fewer candidates remain (thesis: 100).
    pub min_candidates: usize,
    /// Most rounds (thesis: 5; 0 disables).
    pub iterations: usize,
    /// Leave boundary vertices out of the statistics and the candidates
    /// (default true).
    pub skip_boundary: bool,
    /// Move only candidates that stand out toward the viewer (front
    /// coordinate above their neighbours' median), the spikes the thesis
    /// targets (default true).
    pub toward_viewer: bool,
    /// Normals for the curvature (default: area-weighted, outward; see
    /// the module documentation).
    pub normals: NormalParams,
}

impl Default for DespikeParams {
    fn default() -> Self {
        DespikeParams {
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
    /// Checks the parameters; the message names the recipe key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.sigmas > 0.0 && self.sigmas.is_finite()) {
            return Err(format!(
                "despike.sigmas must be positive, not {}",
                self.sigmas
            ));
        }
        if self.iterations > 1000 {
            return Err(format!(
                "despike.iterations must be at most 1000, not {}",
                self.iterations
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
    /// The candidate band `[lo, hi]` of the curvature (mean ± sigmas std).
    pub band: [f64; 2],
    /// Largest front-axis change in this round.
    pub max_shift: f64,
}

/// Why spike removal stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DespikeStop {
    /// Fewer than `min_candidates` candidates remained.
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
    let (tris, _) = orient(
        &mesh.positions,
        &mesh.triangles,
        &topo,
        params.normals.orientation,
    );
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
        let normals = vertex_normals(&mesh.positions, &tris, params.normals.weighting);
        let curv = principal_curvatures(&mesh.positions, &tris, &normals.normals);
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
            stop = DespikeStop::FewCandidates;
            break;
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
        let candidates: Vec<usize> = (0..n)
            .filter(|&v| matches!(value[v], Some(x) if x < band[0] || x > band[1]))
            .collect();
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
            scratch.clear();
            scratch.extend(nb.iter().map(|&u| mesh.positions[u as usize][FRONT_AXIS]));
            let y = crate::measure::median(&mut scratch);
            let d = mesh.positions[v][FRONT_AXIS] - y;
            if !(d.abs() > tiny) || (params.toward_viewer && d < 0.0) {
                continue;
            }
            updates.push((v, y));
        }
        let mut round = DespikeRound {
            candidates: candidates.len(),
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
        .contains("despike.sigmas"));
    }
}
