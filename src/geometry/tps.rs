//! Thin-plate spline warps in 3D (thesis 4.2.1 eq. 4.1 and 5.2).
//!
//! `f(x) = c(x) + sum_j w_j U(|x - x_j|)` with the 3D biharmonic kernel
//! `U(r) = r`. The polynomial part `c` is either a full affine map
//! ([`PolyPart::Affine`], the thesis's `P d` term) or a similarity
//! (rotation, uniform scale, translation) fitted first by Umeyama's method
//! with the spline then taking only a constant term
//! ([`PolyPart::Similarity`]). `U(r) = r` is conditionally negative
//! definite of order 1, so a constant polynomial part already makes the
//! system well posed; with few central landmarks a free affine part
//! extrapolates badly into the periphery (measured in `DESIGN.md`), and the
//! similarity variant behaves better.
//!
//! Regularisation: with weight `lambda >= 0` the spline solves
//! `(K - lambda W^-1) w + P d = Y`, `P^T w = 0` (`W` holds per-point weights,
//! 1 by default). The minus sign is right for this kernel: on the space
//! `P^T w = 0` the matrix `K` is negative definite, so subtracting a
//! positive diagonal keeps it definite for every lambda, whereas adding it
//! (the habit from the 2D `r^2 log r` kernel) crosses zero and blows up.
//! `lambda = 0` interpolates the control points exactly.

use crate::error::{Error, Result};
use crate::mesh;
use nalgebra::{Matrix3, SVD};
use serde::{Deserialize, Serialize};

/// The polynomial part of the spline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PolyPart {
    /// A full affine map (12 parameters), as in the thesis.
    Affine,
    /// A similarity fitted first (7 parameters), then a constant term.
    #[default]
    Similarity,
}

/// A fitted thin-plate spline from source to target space.
#[derive(Debug, Clone)]
pub struct Tps {
    centres: Vec<[f64; 3]>,
    weights: Vec<[f64; 3]>,
    /// The centres and weights again, by coordinate and in blocks of
    /// [`LANES`] (the last block padded with zero weights), for the sums of
    /// [`Tps::apply`] and [`Tps::apply_with_jacobian`].
    blocks: Vec<Block>,
    /// Pre-applied similarity (scale * rotation, translation); identity for Affine.
    pre: ([[f64; 3]; 3], [f64; 3]),
    /// Polynomial part after `pre`: rows [a0; ax; ay; az] (affine) or [a0] (constant).
    poly: Vec<[f64; 3]>,
}

/// How many kernel terms the spline's sums take side by side. The kernel
/// sum is a long chain of square roots; [`LANES`] independent partial
/// sums, added in a fixed order at the end, let the processor overlap
/// them (the same bytes at any thread count, since the order is fixed).
pub const LANES: usize = 4;

/// [`LANES`] centres and their weights, by coordinate.
#[derive(Debug, Clone, Copy)]
struct Block {
    c: [[f64; LANES]; 3],
    w: [[f64; LANES]; 3],
}

fn blocks(centres: &[[f64; 3]], weights: &[[f64; 3]]) -> Vec<Block> {
    centres
        .chunks(LANES)
        .zip(weights.chunks(LANES))
        .map(|(cs, ws)| {
            // A padding lane repeats the block's last centre with no
            // weight: its distance is as finite as a real one's.
            let last = cs[cs.len() - 1];
            let mut b = Block {
                c: [[last[0]; LANES], [last[1]; LANES], [last[2]; LANES]],
                w: [[0.0; LANES]; 3],
            };
            for (l, (c, w)) in cs.iter().zip(ws).enumerate() {
                for k in 0..3 {
                    b.c[k][l] = c[k];
                    b.w[k][l] = w[k];
                }
            }
            b
        })
        .collect()
}

/// Adds the lanes of `a` in a fixed order.
#[inline]
fn lane_sum(a: [f64; LANES]) -> f64 {
    const _: () = assert!(LANES == 4, "lane_sum adds four lanes");
    (a[0] + a[1]) + (a[2] + a[3])
}

/// Refuses a fit of `n` sources to `targets` targets that `poly` cannot
/// make, or a regularisation that is negative or not finite.
fn check_fit(n: usize, targets: usize, lambda: f64, poly: PolyPart) -> Result<()> {
    if n != targets {
        return Err(Error::input(
            "thin-plate spline",
            format!("{n} source points but {targets} targets"),
        ));
    }
    let min = match poly {
        PolyPart::Affine => 4,
        PolyPart::Similarity => 3,
    };
    if n < min {
        return Err(Error::input(
            "thin-plate spline",
            format!(
                "{n} shared landmarks; the {} fit needs at least {min} (add landmarks to the scan or the reference)",
                match poly { PolyPart::Affine => "affine", PolyPart::Similarity => "similarity" }
            ),
        ));
    }
    if !(lambda >= 0.0 && lambda.is_finite()) {
        return Err(Error::setting(
            "thin-plate spline",
            format!("regularisation must be finite and >= 0, not {lambda}"),
        ));
    }
    Ok(())
}

/// Solves the spline's system `a x = b`, refusing a singular one (no
/// solution, or one whose residual is not small against `b`).
fn solve_checked(a: &faer::Mat<f64>, b: &faer::Mat<f64>) -> Result<faer::Mat<f64>> {
    let x = solve_dense(a, b).ok_or_else(|| {
        Error::input(
            "thin-plate spline",
            "the landmarks are degenerate (coincident, or all on one plane for an affine fit); check the landmark files",
        )
    })?;
    // Reject a numerically singular solve.
    let m = a.nrows();
    let mut ax = faer::Mat::<f64>::zeros(m, 3);
    faer::linalg::matmul::matmul(
        ax.as_mut(),
        faer::Accum::Replace,
        a.as_ref(),
        x.as_ref(),
        1.0,
        faer::Par::Seq,
    );
    let (mut resid, mut finite, mut scale) = (0.0f64, true, 1.0f64);
    for k in 0..3 {
        for i in 0..m {
            let r = (ax[(i, k)] - b[(i, k)]).abs();
            finite &= r.is_finite();
            resid = resid.max(r);
            scale = scale.max(b[(i, k)].abs());
        }
    }
    if !finite || resid > 1e-6 * scale {
        return Err(Error::input(
            "thin-plate spline",
            "the landmark system is singular (coincident or coplanar landmarks); check the landmark files",
        ));
    }
    Ok(x)
}

impl Tps {
    /// Fits a spline mapping `src[j]` to `dst[j]`, with regularisation
    /// `lambda` (same length units as the points) and optional per-point
    /// weights (larger = tighter; `None` = all 1).
    pub fn fit(
        src: &[[f64; 3]],
        dst: &[[f64; 3]],
        weights: Option<&[f64]>,
        lambda: f64,
        poly: PolyPart,
    ) -> Result<Tps> {
        let n = src.len();
        check_fit(n, dst.len(), lambda, poly)?;
        let pre = match poly {
            PolyPart::Affine => ([[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]], [0.0; 3]),
            PolyPart::Similarity => umeyama(src, dst, weights)?,
        };
        let xs: Vec<[f64; 3]> = src.iter().map(|&p| apply_linear(&pre, p)).collect();
        let np = match poly {
            PolyPart::Affine => 4,
            PolyPart::Similarity => 1,
        };
        let m = n + np;
        // The system is solved with faer's blocked LU (partial pivoting,
        // one thread, so the same bytes whatever the thread count): the
        // refit solves it 50 times per face with about 410 unknowns, which
        // took 432 ms per face with nalgebra's unblocked LU and takes
        // 261 ms with this one (docs/benchmarks.md).
        let mut a = faer::Mat::<f64>::zeros(m, m);
        // The kernel matrix is symmetric, and |x_i - x_j| is the same
        // bits either way round (the differences only change sign).
        for j in 0..n {
            for i in 0..j {
                let d = mesh::dist(xs[i], xs[j]);
                a[(i, j)] = d;
                a[(j, i)] = d;
            }
        }
        for i in 0..n {
            let w = weights.map_or(1.0, |w| w[i]);
            if lambda > 0.0 {
                if !(w > 0.0) {
                    return Err(Error::input(
                        "thin-plate spline",
                        "weights must be positive",
                    ));
                }
                a[(i, i)] -= lambda / w;
            }
            let row = poly_row(xs[i], np);
            for k in 0..np {
                a[(i, n + k)] = row[k];
                a[(n + k, i)] = row[k];
            }
        }
        // The similarity variant fits the residual after `pre` (apply adds x back).
        let mut b = faer::Mat::<f64>::zeros(m, 3);
        for i in 0..n {
            let y = match poly {
                PolyPart::Affine => dst[i],
                PolyPart::Similarity => mesh::sub(dst[i], xs[i]),
            };
            for k in 0..3 {
                b[(i, k)] = y[k];
            }
        }
        let x = solve_checked(&a, &b)?;
        let row = |r: usize| [x[(r, 0)], x[(r, 1)], x[(r, 2)]];
        let weights: Vec<[f64; 3]> = (0..n).map(row).collect();
        Ok(Tps {
            blocks: blocks(&xs, &weights),
            centres: xs,
            weights,
            pre,
            poly: (n..m).map(row).collect(),
        })
    }

    /// The polynomial part at `x` (after `pre`).
    fn polynomial(&self, x: [f64; 3]) -> [f64; 3] {
        let mut out = self.poly[0];
        if self.poly.len() == 4 {
            for (a, xk) in self.poly[1..].iter().zip(x) {
                out = mesh::add(out, mesh::scale(*a, xk));
            }
        } else {
            out = mesh::add(out, x);
        }
        out
    }

    /// Maps one point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let x = apply_linear(&self.pre, p);
        let mut acc = [[0.0f64; LANES]; 3];
        for b in &self.blocks {
            let mut r = [0.0f64; LANES];
            for (l, r) in r.iter_mut().enumerate() {
                let d = [x[0] - b.c[0][l], x[1] - b.c[1][l], x[2] - b.c[2][l]];
                *r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            }
            for (acc, w) in acc.iter_mut().zip(&b.w) {
                for l in 0..LANES {
                    acc[l] += w[l] * r[l];
                }
            }
        }
        mesh::add(
            self.polynomial(x),
            [lane_sum(acc[0]), lane_sum(acc[1]), lane_sum(acc[2])],
        )
    }

    /// Maps one point and gives the spline's Jacobian there, `J[i][k] =
    /// d f_i / d p_k`. The kernel `|x - x_j|` has a cone at its own centre,
    /// with no derivative; there the term's slope is taken as zero, the
    /// mean of its gradient over every direction (a point of the refit is
    /// usually a centre of the spline it is mapped by).
    pub fn apply_with_jacobian(&self, p: [f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
        let x = apply_linear(&self.pre, p);
        let mut acc = [[0.0f64; LANES]; 3];
        // grad[i][k]: the kernel part of d f_i / d x_k.
        let mut grad = [[[0.0f64; LANES]; 3]; 3];
        for b in &self.blocks {
            let mut r = [0.0f64; LANES];
            let mut u = [[0.0f64; LANES]; 3];
            for l in 0..LANES {
                let d = [x[0] - b.c[0][l], x[1] - b.c[1][l], x[2] - b.c[2][l]];
                r[l] = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let inv = if r[l] > 0.0 { 1.0 / r[l] } else { 0.0 };
                for k in 0..3 {
                    u[k][l] = d[k] * inv;
                }
            }
            for i in 0..3 {
                for l in 0..LANES {
                    acc[i][l] += b.w[i][l] * r[l];
                }
                for k in 0..3 {
                    for l in 0..LANES {
                        grad[i][k][l] += b.w[i][l] * u[k][l];
                    }
                }
            }
        }
        let out = mesh::add(
            self.polynomial(x),
            [lane_sum(acc[0]), lane_sum(acc[1]), lane_sum(acc[2])],
        );
        // d f / d x (after `pre`), then through `pre`'s linear part.
        let mut g = [[0.0f64; 3]; 3];
        for (i, gi) in g.iter_mut().enumerate() {
            for (k, gik) in gi.iter_mut().enumerate() {
                let poly = if self.poly.len() == 4 {
                    self.poly[1 + k][i]
                } else {
                    f64::from(u8::from(i == k))
                };
                *gik = poly + lane_sum(grad[i][k]);
            }
        }
        let a = &self.pre.0;
        let mut j = [[0.0f64; 3]; 3];
        for (ji, gi) in j.iter_mut().zip(&g) {
            for (m, jim) in ji.iter_mut().enumerate() {
                *jim = gi[0] * a[0][m] + gi[1] * a[1][m] + gi[2] * a[2][m];
            }
        }
        (out, j)
    }

    /// Maps every point.
    pub fn apply_all(&self, pts: &[[f64; 3]]) -> Vec<[f64; 3]> {
        pts.iter().map(|&p| self.apply(p)).collect()
    }

    /// The bending term: `-sum_ij w_i . w_j U(|x_i - x_j|)` (non-negative
    /// for a well-posed spline; zero for a pure polynomial map).
    pub fn bending_energy(&self) -> f64 {
        let mut e = 0.0;
        for (ci, wi) in self.centres.iter().zip(&self.weights) {
            for (cj, wj) in self.centres.iter().zip(&self.weights) {
                e -= mesh::dot(*wi, *wj) * mesh::dist(*ci, *cj);
            }
        }
        e
    }
}

fn poly_row(x: [f64; 3], np: usize) -> [f64; 4] {
    if np == 4 {
        [1.0, x[0], x[1], x[2]]
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

/// Applies a linear map `(rows, c)`, `p -> rows p + c`, such as the one
/// [`umeyama`] returns.
pub fn apply_linear(t: &([[f64; 3]; 3], [f64; 3]), p: [f64; 3]) -> [f64; 3] {
    let (r, c) = t;
    [
        mesh::dot(r[0], p) + c[0],
        mesh::dot(r[1], p) + c[1],
        mesh::dot(r[2], p) + c[2],
    ]
}

/// How one point set is aligned onto another: the shape model's
/// Procrustes alignment and the scorer's reconstruction alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Alignment {
    /// Rotation, translation and one scale (Umeyama).
    Similarity,
    /// Rotation and translation only.
    Rigid,
}

impl Alignment {
    /// `similarity` or `rigid`, as in recipes and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Alignment::Similarity => "similarity",
            Alignment::Rigid => "rigid",
        }
    }
}

impl std::str::FromStr for Alignment {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "similarity" => Ok(Alignment::Similarity),
            "rigid" => Ok(Alignment::Rigid),
            _ => Err(format!(
                "unknown alignment `{s}`: expected similarity or rigid"
            )),
        }
    }
}

/// The least-squares map of `how` from `src` onto `dst` (unweighted), as
/// `(rows, c)` for [`apply_linear`]. The rigid map is Umeyama's rotation
/// without its scale, which is the least-squares rotation too, with the
/// translation that then matches the centroids.
pub fn align(
    src: &[[f64; 3]],
    dst: &[[f64; 3]],
    how: Alignment,
) -> Result<([[f64; 3]; 3], [f64; 3])> {
    let (m, c) = umeyama(src, dst, None)?;
    match how {
        Alignment::Similarity => Ok((m, c)),
        Alignment::Rigid => {
            let s = mesh::norm(m[0]);
            let r = m.map(|row| row.map(|x| x / s));
            let n = src.len() as f64;
            let mean = |p: &[[f64; 3]]| {
                mesh::scale(p.iter().fold([0.0; 3], |a, q| mesh::add(a, *q)), 1.0 / n)
            };
            let (ms, md) = (mean(src), mean(dst));
            let rm = [
                mesh::dot(r[0], ms),
                mesh::dot(r[1], ms),
                mesh::dot(r[2], ms),
            ];
            Ok((r, mesh::sub(md, rm)))
        }
    }
}

/// Least-squares similarity `x -> s R x + c` from `src` to `dst` (Umeyama
/// 1991), optionally weighted; returns (s R as rows, c).
pub fn umeyama(
    src: &[[f64; 3]],
    dst: &[[f64; 3]],
    weights: Option<&[f64]>,
) -> Result<([[f64; 3]; 3], [f64; 3])> {
    let n = src.len();
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let wsum: f64 = (0..n).map(w).sum();
    if n < 3 || !(wsum > 0.0) {
        return Err(Error::input(
            "similarity fit",
            format!("{n} points; at least 3 are needed"),
        ));
    }
    // The SVD below iterates without a bound: never give it NaN.
    let finite = |p: &[[f64; 3]]| p.iter().flatten().all(|c| c.is_finite());
    if !(finite(src) && finite(dst) && wsum.is_finite()) {
        return Err(Error::input(
            "similarity fit",
            "a point has a non-finite coordinate",
        ));
    }
    let mut ms = [0.0; 3];
    let mut md = [0.0; 3];
    for i in 0..n {
        ms = mesh::add(ms, mesh::scale(src[i], w(i) / wsum));
        md = mesh::add(md, mesh::scale(dst[i], w(i) / wsum));
    }
    let mut cov = Matrix3::<f64>::zeros();
    let mut var = 0.0;
    for i in 0..n {
        let a = mesh::sub(src[i], ms);
        let b = mesh::sub(dst[i], md);
        var += w(i) / wsum * mesh::dot(a, a);
        for r in 0..3 {
            for c in 0..3 {
                cov[(r, c)] += w(i) / wsum * b[r] * a[c];
            }
        }
    }
    if !(var > 0.0) {
        return Err(Error::input("similarity fit", "all source points coincide"));
    }
    // Finite points can still overflow (coordinates near 1e300); the
    // iteration is bounded besides.
    if !(cov.iter().all(|v| v.is_finite()) && var.is_finite()) {
        return Err(Error::input(
            "similarity fit",
            "the points' coordinates overflow (check their units)",
        ));
    }
    let Some(svd) = SVD::try_new(cov, true, true, f64::EPSILON, 10_000) else {
        return Err(Error::numerical(
            "similarity fit",
            "the SVD did not converge",
        ));
    };
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => return Err(Error::numerical("similarity fit", "SVD failed")),
    };
    let mut d = Matrix3::<f64>::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let trace: f64 = (0..3).map(|k| svd.singular_values[k] * d[(k, k)]).sum();
    let s = trace / var;
    if !(s > 0.0 && s.is_finite()) {
        return Err(Error::input(
            "similarity fit",
            "the points are degenerate (collinear or coincident)",
        ));
    }
    let mut rows = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            rows[a][b] = s * r[(a, b)];
        }
    }
    let rms = [
        mesh::dot(rows[0], ms),
        mesh::dot(rows[1], ms),
        mesh::dot(rows[2], ms),
    ];
    Ok((rows, mesh::sub(md, rms)))
}

/// `a⁻¹ b` by LU with partial pivoting on one thread, or `None` when a
/// pivot is exactly zero or the solution is not finite (a singular `a`).
fn solve_dense(a: &faer::Mat<f64>, b: &faer::Mat<f64>) -> Option<faer::Mat<f64>> {
    use faer::Par;
    let m = a.nrows();
    let mut lu = a.clone();
    let mut row_perm = vec![0usize; m];
    let mut row_perm_inv = vec![0usize; m];
    let mut mem = faer::dyn_stack::MemBuffer::new(
        faer::linalg::lu::partial_pivoting::factor::lu_in_place_scratch::<usize, f64>(
            m,
            m,
            Par::Seq,
            Default::default(),
        ),
    );
    let (_, perm) = faer::linalg::lu::partial_pivoting::factor::lu_in_place(
        lu.as_mut(),
        &mut row_perm,
        &mut row_perm_inv,
        Par::Seq,
        faer::dyn_stack::MemStack::new(&mut mem),
        Default::default(),
    );
    if (0..m).any(|i| lu[(i, i)] == 0.0) {
        return None;
    }
    let mut x = b.clone();
    let mut mem = faer::dyn_stack::MemBuffer::new(
        faer::linalg::lu::partial_pivoting::solve::solve_in_place_scratch::<usize, f64>(
            m,
            b.ncols(),
            Par::Seq,
        ),
    );
    faer::linalg::lu::partial_pivoting::solve::solve_in_place_with_conj(
        lu.as_ref(),
        lu.as_ref(),
        perm,
        faer::Conj::No,
        x.as_mut(),
        Par::Seq,
        faer::dyn_stack::MemStack::new(&mut mem),
    );
    (0..x.ncols())
        .all(|k| (0..m).all(|i| x[(i, k)].is_finite()))
        .then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts() -> Vec<[f64; 3]> {
        vec![
            [0., 0., 0.],
            [10., 1., 0.],
            [0., 12., 2.],
            [1., 2., 9.],
            [7., 8., 3.],
            [-4., 5., 6.],
            [3., -6., 4.],
            [5., 5., -5.],
        ]
    }

    fn warped() -> Vec<[f64; 3]> {
        pts()
            .iter()
            .map(|p| {
                [
                    p[0] + 0.05 * p[1] * p[1],
                    p[1] + (p[2] * 0.3).sin(),
                    p[2] - 0.02 * p[0] * p[1],
                ]
            })
            .collect()
    }

    #[test]
    fn interpolates_its_control_points() {
        for poly in [PolyPart::Affine, PolyPart::Similarity] {
            let t = Tps::fit(&pts(), &warped(), None, 0.0, poly).unwrap();
            for (s, d) in pts().iter().zip(warped()) {
                assert!(mesh::dist(t.apply(*s), d) < 1e-9, "{poly:?}");
            }
        }
    }

    #[test]
    fn reproduces_an_affine_map_everywhere() {
        let a = |p: [f64; 3]| {
            [
                1.1 * p[0] + 0.2 * p[1] - 0.1 * p[2] + 3.0,
                -0.3 * p[0] + 0.9 * p[1] + 0.05 * p[2] - 1.0,
                0.1 * p[0] + 0.1 * p[1] + 1.3 * p[2] + 0.5,
            ]
        };
        let dst: Vec<_> = pts().into_iter().map(a).collect();
        let t = Tps::fit(&pts(), &dst, None, 0.0, PolyPart::Affine).unwrap();
        for q in [[20., -3., 1.], [-7., 7., 7.], [0.5, 0.5, 0.5]] {
            assert!(mesh::dist(t.apply(q), a(q)) < 1e-8);
        }
        assert!(t.bending_energy().abs() < 1e-8);
    }

    #[test]
    fn similarity_variant_reproduces_a_similarity_everywhere() {
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let f = |p: [f64; 3]| {
            [
                1.3 * (c * p[0] - s * p[1]) + 2.0,
                1.3 * (s * p[0] + c * p[1]) - 4.0,
                1.3 * p[2] + 1.0,
            ]
        };
        let dst: Vec<_> = pts().into_iter().map(f).collect();
        let t = Tps::fit(&pts(), &dst, None, 0.0, PolyPart::Similarity).unwrap();
        for q in [[40., -3., 1.], [-7., 70., 7.]] {
            assert!(mesh::dist(t.apply(q), f(q)) < 1e-8);
        }
    }

    #[test]
    fn regularisation_trades_fit_for_smoothness_without_blowing_up() {
        // With the correct sign (K - lambda I) the bending energy falls and
        // the residual grows monotonically with lambda; with the wrong sign
        // the system crosses a singularity for some lambda.
        let mut last_e = f64::INFINITY;
        let mut last_r = -1.0;
        for lambda in [0.0, 0.1, 1.0, 10.0, 100.0, 1e4] {
            let t = Tps::fit(&pts(), &warped(), None, lambda, PolyPart::Affine).unwrap();
            let e = t.bending_energy();
            let r: f64 = pts()
                .iter()
                .zip(warped())
                .map(|(s, d)| mesh::dist(t.apply(*s), d))
                .sum();
            assert!(
                e >= -1e-9 && e <= last_e + 1e-9,
                "lambda {lambda}: energy {e} after {last_e}"
            );
            assert!(
                r >= last_r - 1e-9,
                "lambda {lambda}: residual {r} after {last_r}"
            );
            last_e = e;
            last_r = r;
        }
        assert!(last_e < 1e-3);
    }

    #[test]
    fn the_jacobian_is_the_derivative_of_the_map() {
        // Central differences (step 1e-5) away from the centres, for both
        // polynomial parts and with smoothing.
        for (poly, lambda) in [
            (PolyPart::Affine, 0.0),
            (PolyPart::Similarity, 0.0),
            (PolyPart::Affine, 3.0),
        ] {
            let t = Tps::fit(&pts(), &warped(), None, lambda, poly).unwrap();
            for q in [[1.5, 2.5, 3.5], [-6., 9., 1.], [12., -3., 8.]] {
                let (x, j) = t.apply_with_jacobian(q);
                assert_eq!(x, t.apply(q), "{poly:?}");
                for m in 0..3 {
                    let h = 1e-5;
                    let (mut a, mut b) = (q, q);
                    a[m] += h;
                    b[m] -= h;
                    let (fa, fb) = (t.apply(a), t.apply(b));
                    for i in 0..3 {
                        let fd = (fa[i] - fb[i]) / (2.0 * h);
                        assert!(
                            (j[i][m] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                            "{poly:?} lambda {lambda} at {q:?}: J[{i}][{m}] {} against {fd}",
                            j[i][m]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn an_affine_map_has_its_matrix_as_jacobian_at_a_centre_too() {
        let m = [[1.1, 0.2, -0.1], [-0.3, 0.9, 0.05], [0.1, 0.1, 1.3]];
        let dst: Vec<_> = pts()
            .into_iter()
            .map(|p| apply_linear(&(m, [3.0, -1.0, 0.5]), p))
            .collect();
        let t = Tps::fit(&pts(), &dst, None, 0.0, PolyPart::Affine).unwrap();
        // pts()[4] is a centre: its own cone is left out, and every weight
        // is (about) zero anyway for an affine map.
        let (_, j) = t.apply_with_jacobian(pts()[4]);
        for i in 0..3 {
            for k in 0..3 {
                assert!((j[i][k] - m[i][k]).abs() < 1e-8, "J[{i}][{k}]");
            }
        }
    }

    #[test]
    fn the_padded_lanes_add_nothing() {
        // 5, 6, 7 and 8 centres: every count of padding lanes.
        for n in 5..=8 {
            let src = &pts()[..n];
            let dst = &warped()[..n];
            let t = Tps::fit(src, dst, None, 0.0, PolyPart::Affine).unwrap();
            for (s, d) in src.iter().zip(dst) {
                assert!(mesh::dist(t.apply(*s), *d) < 1e-9, "{n} centres");
            }
        }
    }

    #[test]
    fn too_few_or_degenerate_landmarks_are_errors() {
        let p = pts();
        assert!(Tps::fit(&p[..3], &p[..3], None, 0.0, PolyPart::Affine).is_err());
        let flat: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, (i * i) as f64, 0.0]).collect();
        assert!(Tps::fit(&flat, &flat, None, 0.0, PolyPart::Affine).is_err());
        let same = vec![[1.0, 2.0, 3.0]; 4];
        assert!(Tps::fit(&same, &same, None, 0.0, PolyPart::Similarity).is_err());
    }
}
