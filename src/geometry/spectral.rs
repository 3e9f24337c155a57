//! Laplace-Beltrami eigenpairs: the `k` smallest solutions of the
//! generalised problem `L φ = λ M φ` (cotangent stiffness `L`, lumped mass
//! `M`, see [`super::laplacian`]), M-orthonormal, smallest first.
//!
//! Method: shift-invert block Lanczos with thick restarts. With `M`
//! diagonal the problem is the standard symmetric one for
//! `A = M^{-1/2} L M^{-1/2}`; for a shift `σ < 0` (below the spectrum, so
//! that `L − σ M` is positive definite) the operator
//! `Op = M^{1/2} (L − σ M)^{-1} M^{1/2} = (A − σ)^{-1}` has the wanted
//! eigenvalues as its largest, `θ = 1 / (λ − σ)`. `L − σ M` is factored
//! once with faer's sparse supernodal Cholesky (AMD ordering); each Lanczos
//! step applies `Op` to a block of vectors at once (one pass over the
//! factor for the whole block), removes the block's components along the
//! previous two blocks (the three-term recurrence), then along the whole
//! basis in one block classical Gram-Schmidt pass (matrix-matrix products;
//! a second pass when the Daniel-Gragg-Kaufman-Stewart test asks for it),
//! and orthonormalises it by Cholesky QR. Every other step, and when the
//! basis is full, the Rayleigh-Ritz step diagonalises the small projected
//! matrix; a full basis restarts from the leading Ritz vectors plus the
//! pending block (thick restart, as in Krylov-Schur). A Ritz pair has
//! converged when its residual, read from the Lanczos relation, is below
//! `tolerance × θ`; the iteration stops when the `k` leading ones have.
//! When a block's new directions vanish (the Krylov space is invariant,
//! as with an eigenvalue of multiplicity above the block size, such as
//! many identical disconnected pieces), they are replaced by random ones
//! orthogonal to the basis, and the iteration stops only when two
//! consecutive checks agree on the k-th eigenvalue.
//!
//! The zero eigenvalue is not left to the iteration: its eigenvectors are
//! known (the constants of each connected component), so they are placed
//! in the basis up front and every Lanczos block is kept orthogonal to
//! them. This removes their `θ = 1/|σ|`, by far the largest, from the
//! iteration, where it would amplify rounding in every other vector by
//! `θ_1 / θ_k`. The reported zero eigenvalues are exactly 0.
//!
//! The shift is `σ = −shift × 4π / area`: `4π / area` is the spacing of
//! the eigenvalues by Weyl's law, so the default `shift = 0.01` sits well
//! below `λ_2` on any surface while keeping `L − σ M` positive definite.
//! Vertices with no mass (in no triangle) are left out of the problem;
//! their rows of the eigenvectors are zero. Meshes with few vertices are
//! solved densely.
//!
//! Determinism: the start block comes from a seeded generator, every
//! product runs sequentially (`Par::Seq`), and each eigenvector's sign is
//! fixed (its largest entry is positive), so the results are the same bytes
//! whatever the thread count.

use super::block::{col_norm, orthonormalize_block, project};
use super::laplacian::Laplacian;
use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Accum, Conj, Mat, MatMut, MatRef, Par, Side};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Eigensolver settings (`features.eigen` in the recipe).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EigenParams {
    /// Convergence threshold on the relative residual of a Ritz pair of
    /// the shift-inverted operator (default 1e-10).
    pub tolerance: f64,
    /// Vectors per Lanczos block (default 8).
    pub block_size: usize,
    /// Largest basis, in vectors; 0 picks `2 k + 4 block_size`, capped by
    /// the problem size (default 0).
    pub subspace: usize,
    /// Most restarts before giving up (default 100).
    pub max_restarts: usize,
    /// Shift below the spectrum in units of `4π / area` (default 0.01).
    pub shift: f64,
    /// Seed of the random start block (default 2018).
    pub seed: u64,
    /// Solve on a copy of the mesh simplified to about this many vertices
    /// and carry the eigenpairs back ([`super::coarse`]; default 8000,
    /// about 3 times faster on a 65,000-vertex scan, eigenvalues within
    /// about 1 %, docs/features.md); 0 solves on the mesh itself. Meshes
    /// with at most twice as many vertices are always solved on
    /// themselves. Used by [`super::features::compute_features`];
    /// [`laplace_beltrami_eigen`] itself always solves exactly.
    pub coarse_vertices: usize,
}

impl Default for EigenParams {
    fn default() -> Self {
        EigenParams {
            tolerance: 1e-10,
            block_size: 8,
            subspace: 0,
            max_restarts: 100,
            shift: 0.01,
            seed: 2018,
            coarse_vertices: 8000,
        }
    }
}

impl EigenParams {
    /// Checks the parameters; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.tolerance > 0.0 && self.tolerance < 1e-2) {
            return Err(Error::setting(
                "features.eigen",
                format!(
                    "features.eigen.tolerance must be in (0, 0.01), not {}",
                    self.tolerance
                ),
            ));
        }
        if !(1..=64).contains(&self.block_size) {
            return Err(Error::setting(
                "features.eigen",
                format!(
                    "features.eigen.block_size must be between 1 and 64, not {}",
                    self.block_size
                ),
            ));
        }
        if self.max_restarts == 0 {
            return Err(Error::setting(
                "features.eigen",
                "features.eigen.max_restarts must be at least 1",
            ));
        }
        if self.coarse_vertices != 0 && !(500..=1_000_000).contains(&self.coarse_vertices) {
            return Err(Error::setting(
                "features.eigen",
                format!(
                "features.eigen.coarse_vertices must be 0 (off) or between 500 and 1000000, not {}",
                self.coarse_vertices
            ),
            ));
        }
        if !(self.shift > 0.0 && self.shift.is_finite()) {
            return Err(Error::setting(
                "features.eigen",
                format!("features.eigen.shift must be positive, not {}", self.shift),
            ));
        }
        Ok(())
    }
}

/// How the eigenpairs were found.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EigenInfo {
    /// Vertices in the problem (those with mass).
    pub active_vertices: usize,
    /// True when the problem was small enough to solve densely.
    pub dense: bool,
    /// The shift `σ` (negative).
    pub sigma: f64,
    /// Non-zeros of the Cholesky factor.
    pub factor_nnz: usize,
    /// Thick restarts.
    pub restarts: usize,
    /// Vectors passed through the shift-inverted operator.
    pub applications: usize,
    /// Vertices of the simplified mesh the problem was solved on (0: the
    /// mesh itself; otherwise the factor, restart and application counts
    /// above are that solve's, and `active_vertices` the mesh's). Always
    /// written: the stage cache's encoding (postcard)
    /// has no field names, so a field left out cannot be read back.
    pub coarse_vertices: usize,
}

/// Eigenpairs of `L φ = λ M φ`.
#[derive(Debug, Clone)]
pub struct Eigenpairs {
    /// Eigenvalues, ascending (the first is 0 up to rounding).
    pub values: Vec<f64>,
    /// Eigenvectors as columns (n × k), `Φᵀ M Φ = I`; zero rows for
    /// vertices without mass.
    pub vectors: Mat<f64>,
    /// Solver statistics.
    pub info: EigenInfo,
}

/// The `count` smallest eigenpairs (fewer when the mesh has fewer
/// vertices with mass). Fails with a message naming the recipe key when
/// the iteration does not converge, or when the mesh has no area.
pub fn laplace_beltrami_eigen(
    lap: &Laplacian,
    count: usize,
    params: &EigenParams,
) -> Result<Eigenpairs> {
    params
        .validate()
        .map_err(|e| Error::setting("eigensolver", e.into_message()))?;
    let n_all = lap.n();
    let active: Vec<usize> = (0..n_all).filter(|&v| lap.mass[v] > 0.0).collect();
    let n = active.len();
    let area: f64 = lap.mass.iter().sum();
    if n == 0 || !(area > 0.0) {
        return Err(Error::input(
            "eigensolver",
            "the mesh has no triangle with area",
        ));
    }
    let k = count.min(n);
    let reduced = restrict(lap, &active);
    let mass: Vec<f64> = active.iter().map(|&v| lap.mass[v]).collect();
    let d: Vec<f64> = mass.iter().map(|m| m.sqrt()).collect();
    let sigma = -params.shift * 4.0 * std::f64::consts::PI / area;
    let b = params.block_size.min(n);
    let m = if params.subspace == 0 {
        2 * k + 4 * b
    } else {
        params.subspace.max(k + 2 * b)
    };
    let (values, psi, mut info) = if k == 0 {
        (Vec::new(), Mat::zeros(n, 0), EigenInfo::default())
    } else if n <= (m + 2 * b).max(200) {
        dense_eigen(&reduced, &d, k)?
    } else {
        let locked = kernel(&reduced, &mass);
        let op = ShiftInvert::new(&reduced, &mass, sigma)?;
        lanczos(&op, &locked, k, b, m, params)?
    };
    info.active_vertices = n;
    if !info.dense {
        info.sigma = sigma;
    }
    // φ = M^{-1/2} ψ, scattered back; largest entry positive.
    let mut vectors = Mat::<f64>::zeros(n_all, k);
    for j in 0..k {
        let col = psi.col(j);
        let mut big = 0usize;
        for i in 0..n {
            if col[i].abs() > col[big].abs() {
                big = i;
            }
        }
        let sign = if col[big] < 0.0 { -1.0 } else { 1.0 };
        for (i, &v) in active.iter().enumerate() {
            vectors[(v, j)] = sign * col[i] / d[i];
        }
    }
    Ok(Eigenpairs {
        values,
        vectors,
        info,
    })
}

/// `L` restricted to the `active` vertices (all of them when none is
/// inactive).
fn restrict(lap: &Laplacian, active: &[usize]) -> SparseColMat<usize, f64> {
    let n_all = lap.n();
    if active.len() == n_all {
        return lap.stiffness.clone();
    }
    let mut map = vec![usize::MAX; n_all];
    for (i, &v) in active.iter().enumerate() {
        map[v] = i;
    }
    let (sym, val) = lap.stiffness.parts();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let mut col_ptr = vec![0usize];
    let mut row_idx = Vec::new();
    let mut values = Vec::new();
    for &j in active {
        for p in cp[j]..cp[j + 1] {
            let i = map[ri[p]];
            if i != usize::MAX {
                row_idx.push(i);
                values.push(val[p]);
            }
        }
        col_ptr.push(row_idx.len());
    }
    let n = active.len();
    SparseColMat::new(
        SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        values,
    )
}

/// Dense solution of `D⁻¹ L D⁻¹ ψ = λ ψ` for small meshes.
fn dense_eigen(
    l: &SparseColMat<usize, f64>,
    d: &[f64],
    k: usize,
) -> Result<(Vec<f64>, Mat<f64>, EigenInfo)> {
    let n = d.len();
    let mut a = Mat::<f64>::zeros(n, n);
    let (sym, val) = l.parts();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    for j in 0..n {
        for p in cp[j]..cp[j + 1] {
            let i = ri[p];
            a[(i, j)] = val[p] / (d[i] * d[j]);
        }
    }
    let (s, u) = sym_evd(a.as_ref())?;
    let mut psi = Mat::<f64>::zeros(n, k);
    psi.copy_from(u.as_ref().subcols(0, k));
    let info = EigenInfo {
        dense: true,
        ..EigenInfo::default()
    };
    Ok((s[..k].to_vec(), psi, info))
}

/// Eigen-decomposition of a small symmetric matrix: ascending values and
/// the eigenvectors as columns.
pub(crate) fn sym_evd(a: MatRef<'_, f64>) -> Result<(Vec<f64>, Mat<f64>)> {
    use faer::linalg::evd;
    let n = a.nrows();
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let mut mem = MemBuffer::new(evd::self_adjoint_evd_scratch::<f64>(
        n,
        evd::ComputeEigenvectors::Yes,
        Par::Seq,
        Default::default(),
    ));
    evd::self_adjoint_evd(
        a,
        s.as_mut(),
        Some(u.as_mut()),
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| Error::numerical("eigensolver", format!("dense eigensolver failed: {e:?}")))?;
    let vals: Vec<f64> = (0..n).map(|i| s[i]).collect();
    Ok((vals, u))
}

/// The operator `M^{1/2} (L − σ M)^{-1} M^{1/2}` through a sparse Cholesky
/// factor.
struct ShiftInvert {
    n: usize,
    sigma: f64,
    d: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    factor: Vec<f64>,
}

impl ShiftInvert {
    fn new(l: &SparseColMat<usize, f64>, mass: &[f64], sigma: f64) -> Result<Self> {
        let n = mass.len();
        let fail = |what: &str| Error::numerical("eigensolver", what.to_string());
        // L − σ M: only the diagonal changes.
        let mut a = l.clone();
        {
            let (cp, ri) = {
                let s = l.symbolic();
                (s.col_ptr().to_vec(), s.row_idx().to_vec())
            };
            let val = a.val_mut();
            for j in 0..n {
                for p in cp[j]..cp[j + 1] {
                    if ri[p] == j {
                        val[p] -= sigma * mass[j];
                    }
                }
            }
        }
        let symbolic = factorize_symbolic_cholesky(
            a.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| fail(&format!("symbolic Cholesky failed: {e:?}")))?;
        let mut factor = vec![0.0f64; symbolic.len_val()];
        let mut mem = MemBuffer::new(
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        );
        symbolic
            .factorize_numeric_llt(
                &mut factor,
                a.as_ref(),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| fail(&format!("L − σM is not positive definite: {e:?}")))?;
        Ok(ShiftInvert {
            n,
            sigma,
            d: mass.iter().map(|m| m.sqrt()).collect(),
            symbolic,
            factor,
        })
    }

    /// `x ← Op x` for a block of columns.
    fn apply(&self, mut x: MatMut<'_, f64>, mem: &mut MemBuffer) {
        let n = self.n;
        for j in 0..x.ncols() {
            let mut c = x.rb_mut().col_mut(j);
            for i in 0..n {
                c[i] *= self.d[i];
            }
        }
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            x.rb_mut(),
            Par::Seq,
            MemStack::new(mem),
        );
        for j in 0..x.ncols() {
            let mut c = x.rb_mut().col_mut(j);
            for i in 0..n {
                c[i] *= self.d[i];
            }
        }
    }
}

/// The kernel of `L` in the standard form: one unit vector per connected
/// component `c` (of the pattern of `l`), `ψ_i = sqrt(m_i / area_c)` on
/// `c` and 0 elsewhere (`φ = M^{-1/2} ψ` is the constant `1/sqrt(area_c)`).
/// Components are ordered by their smallest vertex.
fn kernel(l: &SparseColMat<usize, f64>, mass: &[f64]) -> Mat<f64> {
    let n = mass.len();
    let (sym, _) = l.parts();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let mut comp = vec![usize::MAX; n];
    let mut count = 0;
    let mut queue = Vec::new();
    for seed in 0..n {
        if comp[seed] != usize::MAX {
            continue;
        }
        comp[seed] = count;
        queue.clear();
        queue.push(seed);
        let mut head = 0;
        while head < queue.len() {
            let v = queue[head];
            head += 1;
            for &u in &ri[cp[v]..cp[v + 1]] {
                if comp[u] == usize::MAX {
                    comp[u] = count;
                    queue.push(u);
                }
            }
        }
        count += 1;
    }
    let mut area = vec![0.0f64; count];
    for v in 0..n {
        area[comp[v]] += mass[v];
    }
    let mut x = Mat::<f64>::zeros(n, count);
    for v in 0..n {
        x[(v, comp[v])] = (mass[v] / area[comp[v]]).sqrt();
    }
    x
}

/// Thick-restart block Lanczos for the `k` largest eigenpairs of `op`,
/// the first of which are the known kernel vectors `locked` (λ = 0, kept
/// out of the iteration: every new block is orthogonalised against them,
/// which keeps the huge `θ = 1/|σ|` of the kernel from amplifying
/// rounding in the rest). Returns `λ = σ + 1/θ` ascending, the vectors ψ
/// (Euclidean-orthonormal) and statistics.
fn lanczos(
    op: &ShiftInvert,
    locked: &Mat<f64>,
    k: usize,
    b: usize,
    m: usize,
    params: &EigenParams,
) -> Result<(Vec<f64>, Mat<f64>, EigenInfo)> {
    let n = op.n;
    let c = locked.ncols().min(k);
    let mut info = EigenInfo {
        factor_nnz: op.factor.len(),
        ..EigenInfo::default()
    };
    if c == k {
        return Ok((vec![0.0; k], locked.as_ref().subcols(0, k).to_owned(), info));
    }
    // Wanted from the iteration, and the active basis size.
    let kk = k - c;
    let m = m.min(n - c - b).max(kk + b);
    // Ritz vectors kept at a restart.
    let keep = (kk + (m - kk) / 2).min(m - b).max(kk);
    let mut ws = Workspace::new(n, c, m, b, keep);
    ws.v.as_mut()
        .subcols_mut(0, c)
        .copy_from(locked.as_ref().subcols(0, c));
    let mut mem = MemBuffer::new(op.symbolic.solve_in_place_scratch::<f64>(b, Par::Seq));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(params.seed);
    let mut broke_down = ws.start_block(&mut rng);
    let mut since_breakdown = 0usize;
    // (converged count, k-th Ritz value) at the previous check.
    let mut last_check: Option<(usize, f64)> = None;
    let mut s = 0usize;
    // True for the first step after the start or a restart, whose block
    // couples to every kept vector.
    let mut fresh = true;
    let mut since_check = 0usize;
    loop {
        // One block step: the pending block joins the active basis.
        ws.w.copy_from(ws.v.as_ref().subcols(c + s, b));
        op.apply(ws.w.as_mut(), &mut mem);
        info.applications += b;
        let s_new = s + b;
        if ws.block_step(s, fresh, &mut rng) {
            broke_down = true;
            since_breakdown = 0;
        } else {
            since_breakdown += 1;
        }
        fresh = false;
        s = s_new;
        since_check += 1;
        let full = s + b > m;
        // Rayleigh-Ritz when the basis is full, and every other step once
        // it holds enough vectors (a small dense problem, cheap next to a
        // block step), so that the iteration stops as soon as it can.
        if !(full || (s >= kk + b && since_check >= CHECK_EVERY)) {
            continue;
        }
        since_check = 0;
        let (theta_up, y_up) = sym_evd(ws.t.as_ref().submatrix(0, 0, s, s))?;
        // Descending order.
        let theta: Vec<f64> = theta_up.iter().rev().copied().collect();
        let y = Mat::<f64>::from_fn(s, s, |i, j| y_up[(i, s - 1 - j)]);
        let converged = ws.converged(&y, &theta, s, kk, params.tolerance);
        // After a breakdown the basis holds an invariant subspace, whose
        // Ritz pairs are exact, and fresh random directions whose
        // expansion may still reveal larger ones (a multiplicity above the
        // block size): then accept only when two consecutive checks agree
        // on the k-th Ritz value and at least one step has expanded the
        // directions of the last breakdown.
        let settled = !broke_down
            || matches!(last_check, Some((conv, th)) if conv == kk
                && (theta[kk - 1] - th).abs() <= 10.0 * params.tolerance * theta[kk - 1].abs()
                && since_breakdown >= 1);
        let accept = converged == kk && settled;
        last_check = Some((converged, theta[kk - 1]));
        if accept {
            let mut psi = Mat::<f64>::zeros(n, k);
            psi.as_mut()
                .subcols_mut(0, c)
                .copy_from(locked.as_ref().subcols(0, c));
            matmul(
                psi.as_mut().subcols_mut(c, kk),
                Accum::Replace,
                ws.v.as_ref().subcols(c, s),
                y.as_ref().subcols(0, kk),
                1.0,
                Par::Seq,
            );
            let mut values = vec![0.0; c];
            values.extend(theta[..kk].iter().map(|&th| op.sigma + 1.0 / th));
            return Ok((values, psi, info));
        }
        if !full {
            continue;
        }
        if info.restarts >= params.max_restarts {
            return Err(Error::numerical(
                "eigensolver",
                format!(
                    "only {} of {k} eigenpairs converged after {} restarts; \
                     raise features.eigen.max_restarts or features.eigen.subspace, \
                     or loosen features.eigen.tolerance",
                    c + converged,
                    info.restarts
                ),
            ));
        }
        ws.thick_restart(&y, &theta, s, keep);
        s = keep;
        fresh = true;
        info.restarts += 1;
    }
}

/// The block Lanczos iteration's matrices.
struct Workspace {
    /// Locked vectors (`c`), active basis (`m` columns), pending block (`b`).
    v: Mat<f64>,
    /// Projected matrix of the active basis, Vᵀ Op V.
    t: Mat<f64>,
    /// The block being orthogonalised.
    w: Mat<f64>,
    scratch: Mat<f64>,
    h: Mat<f64>,
    h2: Mat<f64>,
    ht: Mat<f64>,
    /// Coupling of the pending block: Op V = V T + Q_pending B E_lastᵀ.
    bmat: Mat<f64>,
    /// The kept Ritz vectors at a restart.
    tmp: Mat<f64>,
    /// Locked vectors and block size.
    c: usize,
    b: usize,
}

impl Workspace {
    fn new(n: usize, c: usize, m: usize, b: usize, keep: usize) -> Workspace {
        Workspace {
            v: Mat::<f64>::zeros(n, c + m + b),
            t: Mat::<f64>::zeros(m + b, m + b),
            w: Mat::<f64>::zeros(n, b),
            scratch: Mat::<f64>::zeros(n, b),
            h: Mat::<f64>::zeros(c + m + b, b),
            h2: Mat::<f64>::zeros(c + m + b, b),
            ht: Mat::<f64>::zeros(b, c + m + b),
            bmat: Mat::<f64>::zeros(b, b),
            tmp: Mat::<f64>::zeros(n, keep),
            c,
            b,
        }
    }

    /// The start block: random, orthogonal to the kernel, orthonormal,
    /// placed as the pending block; true if it broke down.
    fn start_block(&mut self, rng: &mut rand_chacha::ChaCha8Rng) -> bool {
        let (c, b) = (self.c, self.b);
        for j in 0..b {
            for x in self.w.col_as_slice_mut(j) {
                *x = StandardNormal.sample(rng);
            }
        }
        let norms: Vec<f64> = (0..b).map(|j| col_norm(self.w.col(j))).collect();
        let kern = self.v.as_ref().subcols(0, c);
        for _ in 0..2 {
            let mut hk = self.h.as_mut().subrows_mut(0, c);
            project(hk.rb_mut(), kern, self.w.as_ref(), &mut self.ht);
            matmul(self.w.as_mut(), Accum::Add, kern, hk.rb(), -1.0, Par::Seq);
        }
        let broke_down = orthonormalize_block(
            &mut self.w,
            &mut self.scratch,
            kern,
            &norms,
            &mut self.bmat,
            rng,
        );
        self.v.as_mut().subcols_mut(c, b).copy_from(self.w.as_ref());
        broke_down
    }

    /// Orthogonalises `w` = Op Q_s (the basis holding `s` active vectors;
    /// `fresh`: the first step after the start or a restart), enters its
    /// projections into T and appends it, orthonormalised, as the next
    /// pending block; true if it broke down.
    fn block_step(&mut self, s: usize, fresh: bool, rng: &mut rand_chacha::ChaCha8Rng) -> bool {
        let (c, b) = (self.c, self.b);
        let norms: Vec<f64> = (0..b).map(|j| col_norm(self.w.col(j))).collect();
        let s_new = s + b;
        // Local pass: in exact arithmetic Op Q_s only has components along
        // Q_{s-b} and Q_s (and, right after a restart, along every kept
        // Ritz vector).
        let lo = if fresh { 0 } else { s - b };
        let local = self.v.as_ref().subcols(c + lo, s_new - lo);
        self.h.fill(0.0);
        let mut hl = self.h.as_mut().subrows_mut(c + lo, s_new - lo);
        project(hl.rb_mut(), local, self.w.as_ref(), &mut self.ht);
        matmul(self.w.as_mut(), Accum::Add, local, hl.rb(), -1.0, Par::Seq);
        // Full pass against the kernel and the whole basis (the rounding of
        // the operator leaves components of about 1e-12 along every basis
        // vector), repeated when it removed a large part of a column
        // (Daniel-Gragg-Kaufman-Stewart criterion).
        let basis = self.v.as_ref().subcols(0, c + s_new);
        for pass in 0..3 {
            let before: Vec<f64> = (0..b).map(|j| col_norm(self.w.col(j))).collect();
            let mut hf = self.h2.as_mut().subrows_mut(0, c + s_new);
            project(hf.rb_mut(), basis, self.w.as_ref(), &mut self.ht);
            matmul(self.w.as_mut(), Accum::Add, basis, hf.rb(), -1.0, Par::Seq);
            for j in 0..b {
                for i in 0..c + s_new {
                    self.h[(i, j)] += self.h2[(i, j)];
                }
            }
            let again = (0..b).any(|j| col_norm(self.w.col(j)) < 0.7 * before[j]);
            if !again || pass == 2 {
                break;
            }
        }
        // The projection onto the kernel is rounding (it is an invariant
        // subspace): only the active part enters T.
        let t = &mut self.t;
        for j in 0..b {
            for i in 0..s_new {
                let x = self.h[(c + i, j)];
                t[(i, s + j)] = x;
                t[(s + j, i)] = x;
            }
        }
        // The diagonal block is symmetric in exact arithmetic.
        for i in 0..b {
            for j in 0..i {
                let x = 0.5 * (t[(s + i, s + j)] + t[(s + j, s + i)]);
                t[(s + i, s + j)] = x;
                t[(s + j, s + i)] = x;
            }
        }
        let broke_down = orthonormalize_block(
            &mut self.w,
            &mut self.scratch,
            basis,
            &norms,
            &mut self.bmat,
            rng,
        );
        self.v
            .as_mut()
            .subcols_mut(c + s_new, b)
            .copy_from(self.w.as_ref());
        broke_down
    }

    /// How many of the leading `kk` Ritz pairs (`theta`, vectors `y` of the
    /// `s`-vector basis) have converged: the residual of pair i is
    /// ‖B y_i(last block)‖, within `tolerance` of |θ_i|.
    fn converged(&self, y: &Mat<f64>, theta: &[f64], s: usize, kk: usize, tolerance: f64) -> usize {
        let b = self.b;
        (0..kk)
            .take_while(|&i| {
                let mut r2 = 0.0;
                for a in 0..b {
                    let mut x = 0.0;
                    for q in a..b {
                        x += self.bmat[(a, q)] * y[(s - b + q, i)];
                    }
                    r2 += x * x;
                }
                r2.sqrt() <= tolerance * theta[i].abs()
            })
            .count()
    }

    /// Thick restart: the leading `keep` Ritz vectors, then the pending
    /// block, with Op V' = V' Θ + Q_pending (B Y_last).
    fn thick_restart(&mut self, y: &Mat<f64>, theta: &[f64], s: usize, keep: usize) {
        let (c, b) = (self.c, self.b);
        matmul(
            self.tmp.as_mut(),
            Accum::Replace,
            self.v.as_ref().subcols(c, s),
            y.as_ref().subcols(0, keep),
            1.0,
            Par::Seq,
        );
        self.v
            .as_mut()
            .subcols_mut(c, keep)
            .copy_from(self.tmp.as_ref());
        let pending = self.v.as_ref().subcols(c + s, b).to_owned();
        self.v
            .as_mut()
            .subcols_mut(c + keep, b)
            .copy_from(pending.as_ref());
        self.t.fill(0.0);
        for (i, &th) in theta[..keep].iter().enumerate() {
            self.t[(i, i)] = th;
        }
    }
}

/// Block steps between two convergence checks.
const CHECK_EVERY: usize = 2;

/// `‖L φ_i − λ_i M φ_i‖_{M⁻¹}` for every pair: the residual of the
/// standard symmetric form `A ψ − λ ψ` (`A = M^{-1/2} L M^{-1/2}`,
/// `ψ = M^{1/2} φ` of unit length). Divided by [`operator_norm_bound`]
/// it is the backward error of the pair. Shift-invert convergence makes
/// the residual small along the wanted low-frequency directions; what
/// remains is rounding at the scale of the largest eigenvalues, which on
/// meshes with very small triangles is large in absolute terms but moves
/// the eigenvectors by only about `residual / λ_max`.
pub fn residual_norms(lap: &Laplacian, eig: &Eigenpairs) -> Vec<f64> {
    let n = lap.n();
    (0..eig.values.len())
        .map(|j| {
            let phi: Vec<f64> = (0..n).map(|i| eig.vectors[(i, j)]).collect();
            let lphi = lap.apply(&phi);
            let mut s = 0.0;
            for i in 0..n {
                if lap.mass[i] > 0.0 {
                    let r = lphi[i] - eig.values[j] * lap.mass[i] * phi[i];
                    s += r * r / lap.mass[i];
                }
            }
            s.sqrt()
        })
        .collect()
}

/// Gershgorin's upper bound on `‖M^{-1/2} L M^{-1/2}‖₂` (the largest
/// eigenvalue), over the vertices with mass.
pub fn operator_norm_bound(lap: &Laplacian) -> f64 {
    let (sym, val) = lap.stiffness.parts();
    let (cp, ri) = (sym.col_ptr(), sym.row_idx());
    let mut worst: f64 = 0.0;
    for j in 0..lap.n() {
        if !(lap.mass[j] > 0.0) {
            continue;
        }
        let mut s = 0.0;
        for p in cp[j]..cp[j + 1] {
            let i = ri[p];
            if lap.mass[i] > 0.0 {
                s += val[p].abs() / (lap.mass[i] * lap.mass[j]).sqrt();
            }
        }
        worst = worst.max(s);
    }
    worst
}

/// The largest entry of `|Φᵀ M Φ − I|`.
pub fn m_orthonormality_error(lap: &Laplacian, eig: &Eigenpairs) -> f64 {
    let k = eig.values.len();
    let n = lap.n();
    let mut mphi = eig.vectors.clone();
    for j in 0..k {
        for i in 0..n {
            mphi[(i, j)] *= lap.mass[i];
        }
    }
    let g = eig.vectors.transpose() * mphi.as_ref();
    let mut worst: f64 = 0.0;
    for i in 0..k {
        for j in 0..k {
            let e = g[(i, j)] - if i == j { 1.0 } else { 0.0 };
            worst = worst.max(e.abs());
        }
    }
    worst
}
