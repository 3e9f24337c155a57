//! Dense block operations for the block eigensolver: the projection
//! `vᵀ w`, and the orthonormalisation of a block of vectors against a
//! basis (Cholesky QR, with modified Gram-Schmidt and random replacements
//! when the block loses rank).

use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use rand_distr::{Distribution, StandardNormal};

/// `h = vᵀ w` (`h` is `v.ncols() × w.ncols()`). The product is formed into
/// the transpose of `scratch` (a row-major destination), for which faer
/// picks a kernel about 1.7 times faster on these tall, skinny shapes than
/// for a column-major one, then copied.
pub(crate) fn project(
    mut h: MatMut<'_, f64>,
    v: MatRef<'_, f64>,
    w: MatRef<'_, f64>,
    scratch: &mut Mat<f64>,
) {
    let (r, b) = (v.ncols(), w.ncols());
    let mut dst = scratch.as_mut().submatrix_mut(0, 0, b, r);
    matmul(
        dst.rb_mut().transpose_mut(),
        Accum::Replace,
        v.transpose(),
        w,
        1.0,
        Par::Seq,
    );
    h.copy_from(dst.rb().transpose());
}

/// Orthonormalises the columns of `w` (already orthogonalised against
/// `basis`) among themselves, writing the upper-triangular coefficients
/// to `r` (`w_in = Q r`): two rounds of Cholesky QR (each a Gram matrix,
/// a small Cholesky factorisation and one product), which is stable for
/// the well-conditioned blocks of a Lanczos step; a block that is nearly
/// rank-deficient falls back to [`orthonormalize_block_mgs`]. Returns
/// true when a column had to be replaced by a fresh direction (the Krylov
/// space became invariant).
pub(crate) fn orthonormalize_block(
    w: &mut Mat<f64>,
    scratch: &mut Mat<f64>,
    basis: MatRef<'_, f64>,
    norms: &[f64],
    r: &mut Mat<f64>,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> bool {
    let b = w.ncols();
    let mut total = Mat::<f64>::identity(b, b);
    for _round in 0..2 {
        let g = w.transpose() * w.as_ref();
        let Some(rr) = small_cholesky_upper(&g, norms) else {
            return orthonormalize_block_mgs(w, basis, norms, r, rng);
        };
        let rinv = upper_inverse(&rr);
        matmul(
            scratch.as_mut(),
            Accum::Replace,
            w.as_ref(),
            rinv.as_ref(),
            1.0,
            Par::Seq,
        );
        std::mem::swap(w, scratch);
        total = &rr * &total;
    }
    r.copy_from(total.as_ref());
    false
}

/// Upper Cholesky factor `R` of a small symmetric positive definite `g`
/// (`g = Rᵀ R`), or `None` when a pivot is below `1e-12` of its column's
/// scale (or of `norms`, the columns' sizes before orthogonalisation
/// against the basis, squared): a (nearly) dependent column.
pub(crate) fn small_cholesky_upper(g: &Mat<f64>, norms: &[f64]) -> Option<Mat<f64>> {
    let b = g.nrows();
    let mut r = Mat::<f64>::zeros(b, b);
    for j in 0..b {
        let mut d = g[(j, j)];
        for k in 0..j {
            d -= r[(k, j)] * r[(k, j)];
        }
        let scale = g[(j, j)].max(norms[j] * norms[j]);
        if !(d > 1e-20 * scale) || !d.is_finite() {
            return None;
        }
        let dj = d.sqrt();
        r[(j, j)] = dj;
        for i in j + 1..b {
            let mut x = g[(j, i)];
            for k in 0..j {
                x -= r[(k, j)] * r[(k, i)];
            }
            r[(j, i)] = x / dj;
        }
    }
    Some(r)
}

/// Inverse of a small upper-triangular matrix with a non-zero diagonal.
pub(crate) fn upper_inverse(r: &Mat<f64>) -> Mat<f64> {
    let b = r.nrows();
    let mut x = Mat::<f64>::zeros(b, b);
    for j in 0..b {
        x[(j, j)] = 1.0 / r[(j, j)];
        for i in (0..j).rev() {
            let mut s = 0.0;
            for k in i + 1..=j {
                s += r[(i, k)] * x[(k, j)];
            }
            x[(i, j)] = -s / r[(i, i)];
        }
    }
    x
}

/// Orthonormalises the columns of `w` (already orthogonalised against
/// `basis`) among themselves by two passes of modified Gram-Schmidt,
/// writing the upper-triangular coefficients to `r` (`w_in = Q r`). A
/// column that vanishes (relative to `norms`, its size before the
/// orthogonalisation against the basis) is replaced by a random unit
/// vector orthogonal to the basis and the previous columns, with a zero
/// coefficient. Returns true when a column was replaced.
pub(crate) fn orthonormalize_block_mgs(
    w: &mut Mat<f64>,
    basis: MatRef<'_, f64>,
    norms: &[f64],
    r: &mut Mat<f64>,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> bool {
    let n = w.nrows();
    let b = w.ncols();
    let mut replaced = false;
    r.fill(0.0);
    for j in 0..b {
        for _pass in 0..2 {
            for i in 0..j {
                let c = dot_cols(w, i, j);
                r[(i, j)] += c;
                axpy_cols(w, i, j, -c);
            }
        }
        let nrm = col_norm(w.col(j));
        if nrm > 1e-12 * norms[j].max(f64::MIN_POSITIVE) && nrm.is_finite() {
            r[(j, j)] = nrm;
            w.col_as_slice_mut(j).iter_mut().for_each(|x| *x /= nrm);
            continue;
        }
        // Invariant subspace reached: continue with a fresh random
        // direction (a few tries; if the basis already spans everything,
        // the column is left zero, which adds nothing to the projection).
        replaced = true;
        let mut found = false;
        for _attempt in 0..8 {
            for x in w.col_as_slice_mut(j) {
                *x = StandardNormal.sample(rng);
            }
            for _pass in 0..2 {
                if basis.ncols() > 0 {
                    let c = basis.transpose() * w.col(j);
                    let proj = basis * c;
                    let wj = w.col_as_slice_mut(j);
                    for p in 0..n {
                        wj[p] -= proj[p];
                    }
                }
                for i in 0..j {
                    let c = dot_cols(w, i, j);
                    axpy_cols(w, i, j, -c);
                }
            }
            let nx = col_norm(w.col(j));
            if nx > 1e-8 {
                w.col_as_slice_mut(j).iter_mut().for_each(|x| *x /= nx);
                found = true;
                break;
            }
        }
        if !found {
            w.col_as_slice_mut(j).iter_mut().for_each(|x| *x = 0.0);
        }
    }
    replaced
}

/// Euclidean norm of a column (no overflow guard: Lanczos vectors are
/// of order one).
pub(crate) fn col_norm(c: faer::ColRef<'_, f64>) -> f64 {
    (c.transpose() * c).sqrt()
}

/// Dot product of columns `i` and `j` of `w`.
pub(crate) fn dot_cols(w: &Mat<f64>, i: usize, j: usize) -> f64 {
    w.col(i).transpose() * w.col(j)
}

/// Column `j` of `w` += `c` × column `i` (`i < j`).
pub(crate) fn axpy_cols(w: &mut Mat<f64>, i: usize, j: usize, c: f64) {
    let (left, mut right) = w.as_mut().split_at_col_mut(j);
    let qi = left.rb().col(i);
    let mut wj = right.rb_mut().col_mut(0);
    wj += faer::Scale(c) * qi;
}
