//! Laplace-Beltrami eigenpairs through a simplified copy of the mesh: the
//! fast path of the spectral features (issue 18).
//!
//! The exact solver ([`super::spectral`]) works on the whole mesh; on a
//! 65,000-vertex scan the 100 smallest eigenpairs cost about 3 s, most of
//! the build. The wanted modes are smooth (the 100th has a wavelength of
//! about 30 mm on a face), so a mesh with a few millimetres between
//! vertices resolves them almost as well. Here:
//!
//! 1. The mesh is simplified to about `target` vertices by quadric edge
//!    collapse (meshoptimizer's `simplify`, with its regularisation so
//!    that the triangles stay well shaped). Its vertices are a subset of
//!    the mesh's.
//! 2. The eigenpairs of the simplified mesh are found by the exact solver.
//! 3. They are carried back to every vertex of the mesh by a prolongation
//!    that reproduces linear functions: each vertex takes the barycentric
//!    weights of its closest point on the simplified triangles around the
//!    simplified vertex nearest it along the mesh's edges (a multi-source
//!    Dijkstra), so that a point of the upper lip never reads the lower lip
//!    across the mouth however close the two are in space.
//! 4. A Rayleigh-Ritz step on the mesh's own stiffness and mass matrices,
//!    in the span of the carried vectors, gives the eigenpairs returned:
//!    M-orthonormal on the mesh, their values upper bounds of the exact
//!    ones.
//!
//! How close the result comes to the exact solver, and what the build
//! gains, is measured in docs/features.md. Determinism: the
//! simplification, the search and every product run on one thread in a
//! fixed order, and each vector's sign is fixed (its largest entry is
//! positive).

use super::laplacian::{cotan_laplacian, Laplacian, LaplacianParams};
use super::spectral::{laplace_beltrami_eigen, sym_evd, EigenInfo, EigenParams, Eigenpairs};
use super::topology::{EdgeTopology, VertexTriangles};
use crate::error::{Error, Result};
use crate::mesh;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// What the simplification produced, for the face's report.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CoarseInfo {
    /// Vertices of the simplified mesh.
    pub vertices: usize,
    /// Triangles of the simplified mesh.
    pub triangles: usize,
}

/// The `count` smallest eigenpairs of `fine` (the stiffness and mass of
/// `positions` under `triangles`), through a simplified mesh of about
/// `target` vertices (see the module documentation). A mesh with at most
/// `2 target` vertices with mass is solved exactly instead, as is one the
/// simplification cannot bring below that.
pub fn coarse_eigen(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    fine: &Laplacian,
    count: usize,
    target: usize,
    laplacian: &LaplacianParams,
    params: &EigenParams,
) -> Result<(Eigenpairs, Option<CoarseInfo>)> {
    let active = fine.mass.iter().filter(|&&m| m > 0.0).count();
    if target == 0 || active <= 2 * target {
        return Ok((laplace_beltrami_eigen(fine, count, params)?, None));
    }
    let (map, c_pos, c_tri) = simplified(positions, triangles, target);
    if c_pos.len() > active / 2 || c_tri.is_empty() {
        return Ok((laplace_beltrami_eigen(fine, count, params)?, None));
    }
    let c_lap = cotan_laplacian(&c_pos, &c_tri, laplacian)?;
    let c_eig = laplace_beltrami_eigen(&c_lap, count, params)?;
    let k = c_eig.values.len();
    let info = CoarseInfo {
        vertices: c_pos.len(),
        triangles: c_tri.len(),
    };

    let p = prolongation(positions, triangles, fine, &map, &c_pos, &c_tri);
    let (values, vectors) = rayleigh_ritz(fine, &p, &c_eig.vectors, k)?;
    let mut eig_info: EigenInfo = c_eig.info;
    eig_info.active_vertices = active;
    Ok((
        Eigenpairs {
            values,
            vectors,
            info: eig_info,
        },
        Some(info),
    ))
}

/// The mesh simplified to about `target` vertices: for each mesh vertex its
/// index among the kept ones (`u32::MAX` when dropped), the kept vertices'
/// positions in the mesh's order, and the simplified triangles over them.
fn simplified(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    target: usize,
) -> (Vec<u32>, Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let kept = simplify(positions, triangles, target);
    let mut map = vec![u32::MAX; positions.len()];
    for t in &kept {
        for &v in t {
            map[v as usize] = 0;
        }
    }
    let mut c_pos = Vec::new();
    for (v, slot) in map.iter_mut().enumerate() {
        if *slot == 0 {
            *slot = c_pos.len() as u32;
            c_pos.push(positions[v]);
        }
    }
    let c_tri = kept
        .iter()
        .map(|t| [map[t[0] as usize], map[t[1] as usize], map[t[2] as usize]])
        .collect();
    (map, c_pos, c_tri)
}

/// The triangles of the mesh simplified to about `target` vertices (indices
/// into `positions`). The positions are centred and handed over as `f32`.
fn simplify(positions: &[[f64; 3]], triangles: &[[u32; 3]], target: usize) -> Vec<[u32; 3]> {
    let n = positions.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in positions {
        c = mesh::add(c, *p);
    }
    let c = mesh::scale(c, 1.0 / n);
    let pos: Vec<[f32; 3]> = positions
        .iter()
        .map(|p| {
            let d = mesh::sub(*p, c);
            [d[0] as f32, d[1] as f32, d[2] as f32]
        })
        .collect();
    let indices: Vec<u32> = triangles
        .iter()
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .flatten()
        .copied()
        .collect();
    // A disc-like surface has about two triangles per vertex.
    let out = meshopt::simplify_decoder(
        &indices,
        &pos,
        6 * target,
        f32::MAX,
        meshopt::SimplifyOptions::Regularize,
        None,
    );
    out.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
}

/// For each mesh vertex with mass, the simplified vertices (new indices)
/// and weights that carry a function on the simplified mesh to it: itself
/// when it was kept, else the barycentric weights of its closest point on
/// the simplified triangles around its owner, the kept vertex nearest it
/// along the mesh's edges. A vertex that reaches no kept vertex gets none
/// (its rows stay zero).
fn prolongation(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    fine: &Laplacian,
    map: &[u32],
    c_pos: &[[f64; 3]],
    c_tri: &[[u32; 3]],
) -> Prolongation {
    let n = positions.len();
    let (ring_off, ring) = EdgeTopology::new(n, triangles).vertex_rings(false);
    // Multi-source Dijkstra from the kept vertices; the heap pops equal
    // distances by vertex index, so the owners depend on the mesh alone.
    let mut dist = vec![f64::INFINITY; n];
    let mut owner = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    for v in 0..n {
        if map[v] != u32::MAX {
            dist[v] = 0.0;
            owner[v] = map[v];
            heap.push(Reverse((0u64, v as u32)));
        }
    }
    while let Some(Reverse((bits, v))) = heap.pop() {
        let v = v as usize;
        let d = f64::from_bits(bits);
        if d > dist[v] {
            continue;
        }
        for &u in &ring[ring_off[v] as usize..ring_off[v + 1] as usize] {
            let u = u as usize;
            let du = d + mesh::dist(positions[v], positions[u]);
            if du < dist[u] {
                dist[u] = du;
                owner[u] = owner[v];
                heap.push(Reverse((du.to_bits(), u as u32)));
            }
        }
    }
    let nc = c_pos.len();
    let around = VertexTriangles::new(nc, c_tri);
    let mut out = Prolongation {
        rows: vec![0],
        cols: Vec::with_capacity(3 * n),
        weights: Vec::with_capacity(3 * n),
        n_coarse: nc,
    };
    let mut near: Vec<u32> = Vec::with_capacity(64);
    for v in 0..n {
        if fine.mass[v] > 0.0 && owner[v] != u32::MAX {
            if map[v] != u32::MAX {
                out.cols.push(map[v]);
                out.weights.push(1.0);
            } else {
                // The triangles around the owner and around its neighbours:
                // the owner is the nearest kept vertex along the mesh's
                // edges, not always a corner of the triangle the vertex
                // lies over.
                let o = owner[v] as usize;
                near.clear();
                for &t in around.of(o as u32) {
                    for &c in &c_tri[t as usize] {
                        near.extend_from_slice(around.of(c));
                    }
                }
                near.sort_unstable();
                near.dedup();
                let p = positions[v];
                let mut best = (f64::INFINITY, [o as u32; 3], [1.0, 0.0, 0.0]);
                for &t in &near {
                    let tri = c_tri[t as usize];
                    let (q, w) = closest_on_triangle(
                        p,
                        c_pos[tri[0] as usize],
                        c_pos[tri[1] as usize],
                        c_pos[tri[2] as usize],
                    );
                    let d = mesh::dist(p, q);
                    if d < best.0 {
                        best = (d, tri, w);
                    }
                }
                for k in 0..3 {
                    if best.2[k] != 0.0 {
                        out.cols.push(best.1[k]);
                        out.weights.push(best.2[k]);
                    }
                }
            }
        }
        out.rows.push(out.cols.len());
    }
    out
}

/// The prolongation `P` (mesh vertices × simplified vertices) as sparse
/// rows: row `v` holds `weights[rows[v]..rows[v + 1]]` at columns `cols`.
struct Prolongation {
    rows: Vec<usize>,
    cols: Vec<u32>,
    weights: Vec<f64>,
    n_coarse: usize,
}

impl Prolongation {
    /// `Y = P X` for a row-major `X` with `n_coarse` rows of `k` entries;
    /// `Y` is row-major too.
    fn apply(&self, x: &[f64], k: usize) -> Vec<f64> {
        let n = self.rows.len() - 1;
        let mut y = vec![0.0; n * k];
        for (v, yv) in y.chunks_exact_mut(k).enumerate() {
            for p in self.rows[v]..self.rows[v + 1] {
                let (w, c) = (self.weights[p], self.cols[p] as usize);
                for (a, b) in yv.iter_mut().zip(&x[c * k..(c + 1) * k]) {
                    *a += w * b;
                }
            }
        }
        y
    }

    /// `Y = P X` column by column, for a column-major `X` with `n_coarse`
    /// rows: each entry is the same sum, in the same order, as in
    /// [`Prolongation::apply`], without a row-major copy of `X` or `Y`.
    fn apply_columns(&self, x: MatRef<'_, f64>, n: usize) -> Mat<f64> {
        let mut y = Mat::<f64>::zeros(n, x.ncols());
        for c in 0..x.ncols() {
            let xc = x.col(c);
            let mut yc = y.col_mut(c);
            for v in 0..n {
                let mut a = 0.0;
                for p in self.rows[v]..self.rows[v + 1] {
                    a += self.weights[p] * xc[self.cols[p] as usize];
                }
                yc[v] = a;
            }
        }
        y
    }
}

/// The closest point of triangle `abc` to `p` and its barycentric weights
/// (non-negative, summing to one; Ericson, Real-Time Collision Detection,
/// 5.1.5). A degenerate triangle falls back to its nearest vertex.
pub fn closest_on_triangle(
    p: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    c: [f64; 3],
) -> ([f64; 3], [f64; 3]) {
    let ab = mesh::sub(b, a);
    let ac = mesh::sub(c, a);
    let ap = mesh::sub(p, a);
    let d1 = mesh::dot(ab, ap);
    let d2 = mesh::dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = mesh::sub(p, b);
    let d3 = mesh::dot(ab, bp);
    let d4 = mesh::dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (mesh::add(a, mesh::scale(ab, v)), [1.0 - v, v, 0.0]);
    }
    let cp = mesh::sub(p, c);
    let d5 = mesh::dot(ab, cp);
    let d6 = mesh::dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (mesh::add(a, mesh::scale(ac, w)), [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (
            mesh::add(b, mesh::scale(mesh::sub(c, b), w)),
            [0.0, 1.0 - w, w],
        );
    }
    let den = va + vb + vc;
    if !(den.abs() > 1e-300) || !den.is_finite() {
        let ds = [mesh::dist(p, a), mesh::dist(p, b), mesh::dist(p, c)];
        let k = (0..3).min_by(|&i, &j| ds[i].total_cmp(&ds[j])).unwrap_or(0);
        let mut w = [0.0; 3];
        w[k] = 1.0;
        return ([a, b, c][k], w);
    }
    let v = vb / den;
    let w = vc / den;
    let q = mesh::add(a, mesh::add(mesh::scale(ab, v), mesh::scale(ac, w)));
    (q, [1.0 - v - w, v, w])
}

/// Rayleigh-Ritz in the span of `Q = P Φ_c` (the `k` simplified
/// eigenvectors carried to the mesh): the eigenpairs of
/// `Qᵀ L Q y = μ Qᵀ M Q y`, returned as values (ascending, clamped at 0)
/// and vectors `Q y` (M-orthonormal; largest entry positive). The products
/// with `Qᵀ` go through `Pᵀ` and the simplified vectors, so that no dense
/// product runs over the mesh's vertices.
fn rayleigh_ritz(
    fine: &Laplacian,
    p: &Prolongation,
    phi_c: &Mat<f64>,
    k: usize,
) -> Result<(Vec<f64>, Mat<f64>)> {
    let n = fine.n();
    let nc = p.n_coarse;
    // Row-major copies: every product below walks the mesh's rows and
    // handles the k entries of a row at once.
    let phi = row_major(phi_c.as_ref().subcols(0, k));
    let q = p.apply(&phi, k);
    // G_L = Pᵀ L Q and G_M = Pᵀ M Q, row by row of L Q (L symmetric: row
    // j of L Q is column j of L against Q).
    let (gl, gm) = projected(fine, p, &q, k);
    drop(q);
    let phi_m = MatRef::from_row_major_slice(&phi, nc, k);
    let mut a = Mat::<f64>::zeros(k, k);
    let mut b = Mat::<f64>::zeros(k, k);
    matmul(
        a.as_mut(),
        Accum::Replace,
        phi_m.transpose(),
        MatRef::from_row_major_slice(&gl, nc, k),
        1.0,
        Par::Seq,
    );
    matmul(
        b.as_mut(),
        Accum::Replace,
        phi_m.transpose(),
        MatRef::from_row_major_slice(&gm, nc, k),
        1.0,
        Par::Seq,
    );
    symmetrise(&mut a);
    symmetrise(&mut b);
    let (vals, y) = reduced_evd(&a, &b, k)?;
    let r = vals.len();
    // The vectors: P (Φ_c Y).
    let mut phi_y = Mat::<f64>::zeros(nc, r);
    matmul(
        phi_y.as_mut(),
        Accum::Replace,
        phi_m,
        y.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut vectors = p.apply_columns(phi_y.as_ref(), n);
    largest_entry_positive(&mut vectors);
    let values = vals.iter().map(|&l| l.max(0.0)).collect();
    Ok((values, vectors))
}

/// `G_L = Pᵀ L Q` and `G_M = Pᵀ M Q` (row-major, `n_coarse × k`), row by
/// row of `L Q` (L symmetric: row j of L Q is column j of L against Q).
fn projected(fine: &Laplacian, p: &Prolongation, q: &[f64], k: usize) -> (Vec<f64>, Vec<f64>) {
    let (n, nc) = (fine.n(), p.n_coarse);
    let (sym, val) = fine.stiffness.parts();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let mut gl = vec![0.0; nc * k];
    let mut gm = vec![0.0; nc * k];
    let mut row = vec![0.0; k];
    for j in 0..n {
        row.fill(0.0);
        for t in cp[j]..cp[j + 1] {
            let a = val[t];
            let qi = &q[ri[t] * k..(ri[t] + 1) * k];
            for (r, b) in row.iter_mut().zip(qi) {
                *r += a * b;
            }
        }
        let (m, qj) = (fine.mass[j], &q[j * k..(j + 1) * k]);
        for t in p.rows[j]..p.rows[j + 1] {
            let (w, c) = (p.weights[t], p.cols[t] as usize);
            for (g, r) in gl[c * k..(c + 1) * k].iter_mut().zip(&row) {
                *g += w * r;
            }
            for (g, b) in gm[c * k..(c + 1) * k].iter_mut().zip(qj) {
                *g += w * m * b;
            }
        }
    }
    (gl, gm)
}

/// The eigenpairs of the `k × k` pencil `A y = μ B y` (both symmetric):
/// values ascending and `B`-orthonormal vectors, through `B^{-1/2}` from
/// B's eigen-decomposition; a direction B does not see (a carried vector
/// that vanished) is dropped.
fn reduced_evd(a: &Mat<f64>, b: &Mat<f64>, k: usize) -> Result<(Vec<f64>, Mat<f64>)> {
    let (bs, bu) = sym_evd(b.as_ref())?;
    let top = bs.iter().cloned().fold(0.0, f64::max);
    let keep: Vec<usize> = (0..k).filter(|&i| bs[i] > 1e-12 * top).collect();
    if keep.is_empty() {
        return Err(Error::numerical(
            "eigensolver",
            "the simplified mesh's eigenvectors vanish on the mesh",
        ));
    }
    let r = keep.len();
    let mut w = Mat::<f64>::zeros(k, r);
    for (c, &i) in keep.iter().enumerate() {
        let s = 1.0 / bs[i].sqrt();
        for j in 0..k {
            w[(j, c)] = bu[(j, i)] * s;
        }
    }
    let mut aw = Mat::<f64>::zeros(k, r);
    matmul(
        aw.as_mut(),
        Accum::Replace,
        a.as_ref(),
        w.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut cm = Mat::<f64>::zeros(r, r);
    matmul(
        cm.as_mut(),
        Accum::Replace,
        w.transpose(),
        aw.as_ref(),
        1.0,
        Par::Seq,
    );
    symmetrise(&mut cm);
    let (vals, z) = sym_evd(cm.as_ref())?;
    let mut y = Mat::<f64>::zeros(k, r);
    matmul(
        y.as_mut(),
        Accum::Replace,
        w.as_ref(),
        z.as_ref(),
        1.0,
        Par::Seq,
    );
    Ok((vals, y))
}

/// Flips each column of `vectors` whose largest entry (by magnitude, the
/// first of equals) is negative.
fn largest_entry_positive(vectors: &mut Mat<f64>) {
    let n = vectors.nrows();
    for c in 0..vectors.ncols() {
        let mut big = 0usize;
        for i in 0..n {
            if vectors[(i, c)].abs() > vectors[(big, c)].abs() {
                big = i;
            }
        }
        if vectors[(big, c)] < 0.0 {
            for i in 0..n {
                vectors[(i, c)] = -vectors[(i, c)];
            }
        }
    }
}

/// The entries of `m`, row after row.
fn row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(m.nrows() * m.ncols());
    for i in 0..m.nrows() {
        for c in 0..m.ncols() {
            out.push(m[(i, c)]);
        }
    }
    out
}

/// `(S + Sᵀ) / 2` in place.
fn symmetrise(s: &mut Mat<f64>) {
    for i in 0..s.nrows() {
        for j in 0..i {
            let m = 0.5 * (s[(i, j)] + s[(j, i)]);
            s[(i, j)] = m;
            s[(j, i)] = m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::{height_field, icosphere};

    fn solve(m: &crate::mesh::Mesh, count: usize, target: usize) -> (Eigenpairs, Laplacian) {
        let lp = LaplacianParams::default();
        let fine = cotan_laplacian(&m.positions, &m.triangles, &lp).unwrap();
        let (eig, info) = coarse_eigen(
            &m.positions,
            &m.triangles,
            &fine,
            count,
            target,
            &lp,
            &EigenParams::default(),
        )
        .unwrap();
        let info = info.expect("the mesh is large enough to be simplified");
        assert!(
            info.vertices < m.positions.len() / 2,
            "{} of {} vertices kept",
            info.vertices,
            m.positions.len()
        );
        (eig, fine)
    }

    /// On a sphere of radius r the eigenvalues are l (l + 1) / r² with
    /// multiplicity 2 l + 1; through a mesh of a fifth of the vertices the
    /// first three bands stay within a fraction of a percent, and every
    /// value is an upper bound of the exact solver's on the same mesh.
    #[test]
    fn a_sphere_through_a_fifth_of_its_vertices_keeps_its_spectrum() {
        let r = 100.0;
        let m = icosphere(5, r);
        let (eig, fine) = solve(&m, 16, 2000);
        assert!(eig.values[0].abs() < 1e-12, "λ_1 = {}", eig.values[0]);
        for (band, l, tol) in [(1..4, 1.0, 0.002), (4..9, 2.0, 0.004), (9..16, 3.0, 0.008)] {
            let want = l * (l + 1.0) / (r * r);
            for i in band {
                let rel = (eig.values[i] - want) / want;
                assert!(
                    rel.abs() < tol,
                    "λ_{} = {} against {want}: {rel:+.4}",
                    i + 1,
                    eig.values[i]
                );
            }
        }
        let exact = laplace_beltrami_eigen(&fine, 16, &EigenParams::default()).unwrap();
        for i in 1..16 {
            assert!(
                eig.values[i] >= exact.values[i] * (1.0 - 1e-9),
                "λ_{}: {} below the exact {}",
                i + 1,
                eig.values[i],
                exact.values[i]
            );
        }
        // M-orthonormal on the whole mesh.
        for a in 0..16 {
            for b in 0..16 {
                let dot: f64 = (0..fine.n())
                    .map(|v| fine.mass[v] * eig.vectors[(v, a)] * eig.vectors[(v, b)])
                    .sum();
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-9, "<φ_{a}, φ_{b}>_M = {dot}");
            }
        }
    }

    /// The prolongation reproduces linear functions: on a plane, every
    /// vertex's weights put it back where it is.
    #[test]
    fn the_prolongation_reproduces_the_plane() {
        let m = height_field(80, 80, 50.0, |x, z| 0.2 * x - 0.1 * z);
        let lp = LaplacianParams::default();
        let fine = cotan_laplacian(&m.positions, &m.triangles, &lp).unwrap();
        let (map, c_pos, c_tri) = simplified(&m.positions, &m.triangles, 600);
        let n = m.positions.len();
        assert!(c_pos.len() < n / 4, "{} of {n} kept", c_pos.len());
        let p = prolongation(&m.positions, &m.triangles, &fine, &map, &c_pos, &c_tri);
        let mut worst = 0.0f64;
        for v in 0..n {
            let mut x = [0.0; 3];
            let mut total = 0.0;
            for t in p.rows[v]..p.rows[v + 1] {
                x = mesh::add(x, mesh::scale(c_pos[p.cols[t] as usize], p.weights[t]));
                total += p.weights[t];
            }
            assert!(
                (total - 1.0).abs() < 1e-12,
                "vertex {v}: weights sum to {total}"
            );
            worst = worst.max(mesh::dist(x, m.positions[v]));
        }
        assert!(worst < 1e-9, "a vertex is carried {worst} mm away");
    }

    #[test]
    fn a_small_mesh_is_solved_on_itself() {
        let m = icosphere(3, 10.0);
        let lp = LaplacianParams::default();
        let fine = cotan_laplacian(&m.positions, &m.triangles, &lp).unwrap();
        let (eig, info) = coarse_eigen(
            &m.positions,
            &m.triangles,
            &fine,
            10,
            400,
            &lp,
            &EigenParams::default(),
        )
        .unwrap();
        assert!(info.is_none(), "642 vertices are not simplified to 400");
        let exact = laplace_beltrami_eigen(&fine, 10, &EigenParams::default()).unwrap();
        assert_eq!(eig.values, exact.values);
    }

    #[test]
    fn the_closest_point_of_a_triangle_and_its_weights() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]);
        let (q, w) = closest_on_triangle([0.5, 0.5, 3.0], a, b, c);
        assert_eq!(q, [0.5, 0.5, 0.0]);
        assert!((w[0] - 0.5).abs() < 1e-12 && (w[1] - 0.25).abs() < 1e-12);
        assert_eq!(
            closest_on_triangle([-1.0, -1.0, 0.0], a, b, c),
            (a, [1.0, 0.0, 0.0])
        );
        assert_eq!(closest_on_triangle([3.0, -1.0, 1.0], a, b, c).0, b);
        let (q, w) = closest_on_triangle([1.0, -2.0, 0.0], a, b, c);
        assert_eq!((q, w), ([1.0, 0.0, 0.0], [0.5, 0.5, 0.0]));
        let (q, w) = closest_on_triangle([2.0, 2.0, 0.0], a, b, c);
        assert!((q[0] - 1.0).abs() < 1e-12 && (q[1] - 1.0).abs() < 1e-12);
        assert!((w[1] - 0.5).abs() < 1e-12 && (w[2] - 0.5).abs() < 1e-12);
    }
}
