//! The cotangent Laplacian and the lumped mass matrix of a triangle mesh.
//!
//! The stiffness matrix `L` is the linear finite-element discretisation of
//! the Laplace-Beltrami operator: `L_ij = -(cot α_ij + cot β_ij) / 2` over
//! the one or two triangles at edge `ij`, and `L_ii = -Σ_j L_ij`, so that
//! `L` is symmetric positive semidefinite with the constants (per
//! connected component) in its null space. It is the sum of the per-
//! triangle stiffness matrices, each positive semidefinite, so obtuse
//! triangles (negative weights) and non-manifold edges (more than two
//! triangles) keep it semidefinite. Boundaries get the natural (Neumann)
//! condition, which is right for open scans.
//!
//! Near-degenerate triangles are handled by *intrinsic mollification*
//! (Sharp and Crane, "A Laplacian for nonmanifold triangle meshes", 2020):
//! every edge length is increased by the same `δ`, just enough that each
//! triangle satisfies the triangle inequality by a margin of
//! `mollify × mean edge length`; cotangents and areas are then computed
//! from the lengths alone (law of cosines, Heron). A mesh without slivers
//! gets `δ = 0`; a zero-area triangle gets a tiny positive area instead of
//! an infinite cotangent. Triangles that repeat a vertex are skipped.
//!
//! The mass matrix is lumped *barycentrically*: each vertex gets a third
//! of the (mollified) area of each of its triangles. It is positive for
//! every vertex in a triangle and zero for isolated vertices, which the
//! eigensolver leaves out (see [`super::spectral`]).

use super::topology::{repeats_vertex, EdgeTopology};
use crate::error::{Error, Result};
use crate::mesh::dist;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use serde::{Deserialize, Serialize};

/// Laplacian settings (`features.laplacian` in the recipe).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaplacianParams {
    /// Smallest triangle-inequality margin, relative to the mean edge
    /// length, that mollification enforces (default 1e-6).
    pub mollify: f64,
}

impl Default for LaplacianParams {
    fn default() -> Self {
        LaplacianParams { mollify: 1e-6 }
    }
}

impl LaplacianParams {
    /// Checks the parameters; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.mollify >= 0.0 && self.mollify < 0.1) {
            return Err(Error::setting(
                "features.laplacian",
                format!(
                    "features.laplacian.mollify must be in [0, 0.1), not {}",
                    self.mollify
                ),
            ));
        }
        Ok(())
    }
}

/// The stiffness and lumped mass matrices of a mesh.
#[derive(Debug, Clone)]
pub struct Laplacian {
    /// `L`, n × n, both triangles stored, columns sorted; symmetric
    /// positive semidefinite.
    pub stiffness: SparseColMat<usize, f64>,
    /// The diagonal of the lumped mass matrix `M` (barycentric areas).
    pub mass: Vec<f64>,
    /// The length added to every edge by mollification (0 when none).
    pub mollify_delta: f64,
    /// Triangles that entered the matrices.
    pub triangles_used: usize,
}

impl Laplacian {
    /// The number of vertices.
    pub fn n(&self) -> usize {
        self.mass.len()
    }

    /// `y = L x`.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        let l = self.stiffness.as_ref();
        let (sym, val) = l.parts();
        let (cp, ri) = (sym.col_ptr(), sym.row_idx());
        let mut y = vec![0.0; self.n()];
        // Symmetric: y_j = Σ_i L_ij x_i over column j.
        for (j, yj) in y.iter_mut().enumerate() {
            let mut s = 0.0;
            for p in cp[j]..cp[j + 1] {
                s += val[p] * x[ri[p]];
            }
            *yj = s;
        }
        y
    }

    /// The entries of `L` as (row, column, value) triplets, column by column.
    pub fn triplets(&self) -> Vec<(usize, usize, f64)> {
        let (sym, val) = self.stiffness.parts();
        let (cp, ri) = (sym.col_ptr(), sym.row_idx());
        let mut out = Vec::with_capacity(val.len());
        for j in 0..self.n() {
            for p in cp[j]..cp[j + 1] {
                out.push((ri[p], j, val[p]));
            }
        }
        out
    }
}

/// Area from three side lengths (Heron, in the cancellation-free order).
pub fn heron(a: f64, b: f64, c: f64) -> f64 {
    let mut s = [a, b, c];
    s.sort_by(|x, y| y.total_cmp(x));
    let [a, b, c] = s;
    let q = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    0.25 * q.max(0.0).sqrt()
}

/// Builds `L` and `M` for `positions` under `triangles` (any winding).
/// Fails on non-finite coordinates or when every triangle is degenerate
/// to a point.
pub fn cotan_laplacian(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    params: &LaplacianParams,
) -> Result<Laplacian> {
    let n = positions.len();
    if positions.iter().flatten().any(|c| !c.is_finite()) {
        return Err(Error::input(
            "laplacian",
            "a vertex has a non-finite coordinate",
        ));
    }
    // Edge lengths per triangle (l[k] opposite corner k), mean, and the
    // smallest triangle-inequality margin.
    let mut lengths = Vec::with_capacity(triangles.len());
    let mut sum = 0.0;
    let mut min_margin = f64::INFINITY;
    for t in triangles {
        if repeats_vertex(t) {
            lengths.push(None);
            continue;
        }
        let p = t.map(|i| positions[i as usize]);
        let l = [dist(p[1], p[2]), dist(p[2], p[0]), dist(p[0], p[1])];
        sum += l[0] + l[1] + l[2];
        for k in 0..3 {
            min_margin = min_margin.min(l[(k + 1) % 3] + l[(k + 2) % 3] - l[k]);
        }
        lengths.push(Some(l));
    }
    let used = lengths.iter().filter(|l| l.is_some()).count();
    let mean = if used > 0 {
        sum / (3 * used) as f64
    } else {
        0.0
    };
    if used > 0 && !(mean > 0.0) {
        return Err(Error::input(
            "laplacian",
            "every triangle has zero size (all its vertices coincide)",
        ));
    }
    let delta = if used > 0 {
        (params.mollify * mean - min_margin).max(0.0)
    } else {
        0.0
    };
    let topo = EdgeTopology::new(n, triangles);
    let (col_ptr, row_idx) = topo.vertex_rings(true);
    let col_ptr: Vec<usize> = col_ptr.into_iter().map(|x| x as usize).collect();
    let row_idx: Vec<usize> = row_idx.into_iter().map(|x| x as usize).collect();
    let mut values = vec![0.0f64; row_idx.len()];
    let mut mass = vec![0.0f64; n];
    let find = |col: usize, row: usize| -> usize {
        let s = &row_idx[col_ptr[col]..col_ptr[col + 1]];
        col_ptr[col] + s.binary_search(&row).unwrap_or_else(|_| unreachable!())
    };
    let diag: Vec<usize> = (0..n).map(|v| find(v, v)).collect();
    for (t, l) in triangles.iter().zip(&lengths) {
        let Some(l) = l else { continue };
        let l = l.map(|x| x + delta);
        let area = heron(l[0], l[1], l[2]);
        if !(area > 0.0) {
            // Only possible without mollification (mollify = 0).
            continue;
        }
        for &v in t {
            mass[v as usize] += area / 3.0;
        }
        let l2 = l.map(|x| x * x);
        for k in 0..3 {
            let (i, j) = (t[(k + 1) % 3] as usize, t[(k + 2) % 3] as usize);
            let cot = (l2[(k + 1) % 3] + l2[(k + 2) % 3] - l2[k]) / (4.0 * area);
            let w = 0.5 * cot;
            values[find(j, i)] -= w;
            values[find(i, j)] -= w;
            values[diag[i]] += w;
            values[diag[j]] += w;
        }
    }
    let sym = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    Ok(Laplacian {
        stiffness: SparseColMat::new(sym, values),
        mass,
        mollify_delta: delta,
        triangles_used: used,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives;

    #[test]
    fn single_triangle_matches_the_hand_computed_stiffness() {
        // Right isosceles triangle with legs 1: cot 90° = 0, cot 45° = 1.
        let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let lap = cotan_laplacian(&pos, &[[0, 1, 2]], &LaplacianParams::default()).unwrap();
        assert_eq!(lap.mollify_delta, 0.0);
        let mut dense = [[0.0; 3]; 3];
        for (i, j, v) in lap.triplets() {
            dense[i][j] = v;
        }
        let expect = [[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]];
        for i in 0..3 {
            for j in 0..3 {
                assert!((dense[i][j] - expect[i][j]).abs() < 1e-15, "{i}{j}");
            }
            assert!((lap.mass[i] - 1.0 / 6.0).abs() < 1e-15);
        }
    }

    #[test]
    fn constants_are_in_the_kernel_and_the_form_is_the_dirichlet_energy() {
        let m = primitives::icosphere(3, 1.0);
        let lap = cotan_laplacian(&m.positions, &m.triangles, &LaplacianParams::default()).unwrap();
        let ones = vec![1.0; m.n_vertices()];
        assert!(lap.apply(&ones).iter().all(|v| v.abs() < 1e-12));
        // For f = z, x^T L x is the Dirichlet energy of the piecewise-linear
        // interpolant, which converges to ∫|∇z|² = 8π/3 on the unit sphere.
        let z: Vec<f64> = m.positions.iter().map(|p| p[2]).collect();
        let e: f64 = lap.apply(&z).iter().zip(&z).map(|(a, b)| a * b).sum();
        let exact = 8.0 * std::f64::consts::PI / 3.0;
        assert!((e / exact - 1.0).abs() < 0.01, "{e} vs {exact}");
        let total: f64 = lap.mass.iter().sum();
        assert!((total - m.area()).abs() < 1e-12);
    }

    #[test]
    fn slivers_are_mollified_and_isolated_vertices_get_no_mass() {
        let pos = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 0.0, 0.0], // collinear with 0 and 1
            [0.5, 1.0, 0.0],
            [3.0, 3.0, 3.0], // isolated
        ];
        let tris = [[0, 1, 3], [1, 0, 2]];
        let lap = cotan_laplacian(&pos, &tris, &LaplacianParams::default()).unwrap();
        assert!(lap.mollify_delta > 0.0);
        assert!(lap.stiffness.val().iter().all(|v| v.is_finite()));
        assert!(lap.mass[2] > 0.0);
        assert_eq!(lap.mass[4], 0.0);
        let ones = vec![1.0; 5];
        assert!(lap.apply(&ones).iter().all(|v| v.abs() < 1e-6));
        let bad = [[0.0, f64::NAN, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(cotan_laplacian(&bad, &[[0, 1, 2]], &LaplacianParams::default()).is_err());
    }
}
