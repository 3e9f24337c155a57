//! The cotangent Laplacian's spectrum: exact answers on the unit sphere
//! first (eigenvalues l(l+1) with multiplicity 2l+1), then residuals,
//! M-orthonormality and determinism, agreement with a dense solver, and a
//! real scan.

use crate::common;

use facecorpus::geometry::laplacian::{cotan_laplacian, Laplacian, LaplacianParams};
use facecorpus::geometry::primitives;
use facecorpus::geometry::spectral::{
    laplace_beltrami_eigen, m_orthonormality_error, operator_norm_bound, residual_norms,
    EigenParams, Eigenpairs,
};
use facecorpus::io;
use facecorpus::mesh::Mesh;

fn lap(m: &Mesh) -> Laplacian {
    cotan_laplacian(&m.positions, &m.triangles, &LaplacianParams::default()).unwrap()
}

fn eig(l: &Laplacian, k: usize) -> Eigenpairs {
    laplace_beltrami_eigen(l, k, &EigenParams::default()).unwrap()
}

/// Worst relative error of the eigenvalues against l(l+1), per l.
fn sphere_errors(values: &[f64]) -> Vec<f64> {
    let mut i = 0;
    (0..10usize)
        .map(|l| {
            let exact = (l * (l + 1)) as f64;
            let mut worst: f64 = 0.0;
            for _ in 0..2 * l + 1 {
                worst = worst.max((values[i] - exact).abs() / exact.max(1.0));
                i += 1;
            }
            worst
        })
        .collect()
}

#[test]
fn unit_sphere_eigenvalues_approach_l_times_l_plus_one() {
    // 100 eigenpairs are exactly the spherical harmonics of degree 0..9.
    let coarse = eig(&lap(&primitives::icosphere(4, 1.0)), 100);
    let fine_lap = lap(&primitives::icosphere(5, 1.0));
    let fine = eig(&fine_lap, 100);
    let (ec, ef) = (sphere_errors(&coarse.values), sphere_errors(&fine.values));
    let show = |e: &[f64]| e.iter().map(|x| format!("{x:.1e}")).collect::<Vec<_>>();
    println!(
        "level 4 errors {:?}\nlevel 5 errors {:?}",
        show(&ec),
        show(&ef)
    );
    assert!(fine.values[0].abs() < 1e-9);
    for l in 1..10 {
        // Within 1 % on the 10,242-vertex sphere (measured 2.4e-8 for l = 1
        // up to 8.3e-3 for l = 9) ...
        assert!(ef[l] < 0.01, "l = {l}: {}", ef[l]);
        // ... and converging at second order: one subdivision (h / 2)
        // divides the error by about 4 (measured 3.9 to 13).
        if l >= 2 {
            assert!(ec[l] / ef[l] > 3.0, "l = {l}: {} -> {}", ec[l], ef[l]);
        }
    }
    // Multiplicity 2l + 1: the clusters do not overlap; every gap between
    // degrees is far wider than the spread within one.
    let mut i = 0;
    for l in 0..9usize {
        let group = &fine.values[i..i + 2 * l + 1];
        let next = fine.values[i + 2 * l + 1];
        let spread = group[group.len() - 1] - group[0];
        let gap = next - group[group.len() - 1];
        assert!(gap > 10.0 * spread, "l = {l}: spread {spread}, gap {gap}");
        i += 2 * l + 1;
    }
    // Residuals and M-orthonormality.
    let r = residual_norms(&fine_lap, &fine);
    let worst = r.iter().copied().fold(0.0, f64::max);
    // Measured 1.6e-8 = 1.8e-10 λ_100.
    assert!(worst < 1e-8 * fine.values[99], "residual {worst}");
    assert!(worst < 1e-10 * operator_norm_bound(&fine_lap));
    assert!(m_orthonormality_error(&fine_lap, &fine) < 1e-10);
}

#[test]
fn lanczos_matches_a_dense_solver() {
    // 642 vertices: small enough for a dense reference, above the dense
    // threshold of the solver.
    let m = primitives::icosphere(3, 2.5);
    let l = lap(&m);
    let e = eig(&l, 60);
    assert!(!e.info.dense);
    let n = m.n_vertices();
    let mut a = faer::Mat::<f64>::zeros(n, n);
    for (i, j, v) in l.triplets() {
        a[(i, j)] = v / (l.mass[i] * l.mass[j]).sqrt();
    }
    let dense = a.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
    for k in 0..60 {
        assert!(
            (e.values[k] - dense[k]).abs() < 1e-10 * dense[59],
            "{k}: {} vs {}",
            e.values[k],
            dense[k]
        );
    }
    // The constant mode is 1 / sqrt(area).
    let c = 1.0 / m.area().sqrt();
    for v in 0..n {
        assert!((e.vectors[(v, 0)] - c).abs() < 1e-9 * c);
    }
}

#[test]
fn results_are_the_same_bytes_for_any_thread_count() {
    let m = primitives::icosphere(4, 1.0);
    let l = lap(&m);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| eig(&l, 50))
    };
    let (a, b, c) = (run(1), run(2), run(2));
    for other in [&b, &c] {
        assert_eq!(
            a.values.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            other.values.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        for j in 0..50 {
            for i in 0..m.n_vertices() {
                assert_eq!(a.vectors[(i, j)].to_bits(), other.vectors[(i, j)].to_bits());
            }
        }
    }
}

#[test]
fn separate_components_and_isolated_vertices() {
    // Two spheres: two zero eigenvalues. An extra isolated vertex has no
    // mass, is left out, and gets zero in every eigenvector.
    let a = primitives::icosphere(3, 1.0);
    let mut m = a.clone();
    let off = m.positions.len() as u32;
    m.positions
        .extend(a.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    m.triangles
        .extend(a.triangles.iter().map(|t| t.map(|i| i + off)));
    m.positions.push([100.0, 100.0, 100.0]);
    let l = lap(&m);
    assert_eq!(l.mass[m.positions.len() - 1], 0.0);
    let e = eig(&l, 10);
    assert_eq!(e.info.active_vertices, m.positions.len() - 1);
    assert!(e.values[0].abs() < 1e-9 && e.values[1].abs() < 1e-9);
    // Each sphere alone: 0, 2 (x3), 6 (x5) ... so 2 (x6) next.
    let single = eig(&lap(&a), 4);
    for k in 2..8 {
        assert!((e.values[k] - single.values[1 + (k - 2) / 2]).abs() < 1e-6);
    }
    for j in 0..10 {
        assert_eq!(e.vectors[(m.positions.len() - 1, j)], 0.0);
    }
    assert!(residual_norms(&l, &e)
        .iter()
        .all(|&r| r < 1e-8 * e.values[9]));
}

/// Vertex-connected components of the vertices in triangles (union-find).
fn components(m: &Mesh) -> usize {
    let mut parent: Vec<usize> = (0..m.n_vertices()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for t in &m.triangles {
        for k in 1..3 {
            let (a, b) = (
                find(&mut parent, t[0] as usize),
                find(&mut parent, t[k] as usize),
            );
            parent[a] = b;
        }
    }
    let mut used = vec![false; m.n_vertices()];
    for t in &m.triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    (0..m.n_vertices())
        .filter(|&v| used[v] && find(&mut parent, v) == v)
        .count()
}

#[test]
fn a_real_scan_gives_small_residuals_and_m_orthonormal_vectors() {
    let path = common::samples().join("meshmonk/DemoFace_10K.obj");
    let m = io::read_mesh(&path, None, &io::ReadOptions::default()).unwrap();
    let l = lap(&m);
    let e = eig(&l, 100);
    assert_eq!(e.values.len(), 100);
    assert!(e.values.windows(2).all(|w| w[0] <= w[1]));
    // One zero eigenvalue per vertex-connected piece, then positive ones.
    let zeros = e
        .values
        .iter()
        .filter(|&&x| x.abs() < 1e-9 * e.values[99])
        .count();
    assert_eq!(zeros, components(&m));
    assert!(e.values[zeros] > 1e-6 * e.values[99]);
    // This decimated scan has vertex areas from 5e-4 to 450 mm², so ‖A‖
    // is about 2e8 times λ_100: the residual is judged as a backward error,
    // relative to ‖A‖ (measured 1e-12).
    let r = residual_norms(&l, &e);
    let worst = r.iter().copied().fold(0.0, f64::max);
    let norm = operator_norm_bound(&l);
    println!(
        "DemoFace: λ_100 = {:.4e}, ‖A‖ <= {norm:.2e}, worst residual {worst:.2e} \
         (backward error {:.1e}), {:?}",
        e.values[99],
        worst / norm,
        e.info
    );
    assert!(worst < 1e-10 * norm, "residual {worst}");
    assert!(m_orthonormality_error(&l, &e) < 1e-10);
    // The eigenvalues are converged far beyond the residual: a run at a
    // tolerance 100 times tighter moves none by more than 1e-10 relative.
    let tight = laplace_beltrami_eigen(
        &l,
        100,
        &EigenParams {
            tolerance: 1e-12,
            ..EigenParams::default()
        },
    )
    .unwrap();
    for k in 0..100 {
        let d = (tight.values[k] - e.values[k]).abs();
        assert!(d <= 1e-10 * e.values[99], "λ_{k}: {d}");
    }
}

#[test]
fn many_identical_pieces_exhaust_the_krylov_space() {
    // 120 copies of one irregular tetrahedron: 120 zero eigenvalues, then
    // each of the tetrahedron's three others 120 times. A random block
    // spans the whole (3-dimensional per copy, 3-valued) spectrum after a
    // few steps, so the iteration must restart from fresh directions.
    let tet = Mesh::new(
        vec![[0., 0., 0.], [1.2, 0., 0.], [0.1, 0.9, 0.], [0.3, 0.2, 1.4]],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    );
    let single = eig(&lap(&tet), 4);
    let mut m = Mesh::default();
    for c in 0..120u32 {
        m.positions.extend(
            tet.positions
                .iter()
                .map(|p| [p[0] + 3.0 * c as f64, p[1], p[2]]),
        );
        m.triangles
            .extend(tet.triangles.iter().map(|t| t.map(|i| i + 4 * c)));
    }
    let l = lap(&m);
    let e = eig(&l, 130);
    assert!(!e.info.dense);
    println!(
        "single {:?}\nmany {:?} {:?}",
        single.values,
        &e.values[118..130],
        e.info
    );
    assert!(e.values[..120].iter().all(|&x| x == 0.0));
    for k in 120..130 {
        assert!((e.values[k] - single.values[1]).abs() < 1e-10 * single.values[1]);
    }
    assert!(residual_norms(&l, &e)
        .iter()
        .all(|&r| r < 1e-9 * single.values[3]));
    assert!(m_orthonormality_error(&l, &e) < 1e-10);
}

#[test]
fn bad_parameters_and_empty_meshes_are_refused_clearly() {
    let m = primitives::icosphere(2, 1.0);
    let l = lap(&m);
    let bad = EigenParams {
        block_size: 0,
        ..EigenParams::default()
    };
    let err = laplace_beltrami_eigen(&l, 10, &bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("features.eigen.block_size"), "{err}");
    let empty = cotan_laplacian(&[[0.0; 3]; 3], &[], &LaplacianParams::default()).unwrap();
    let err = laplace_beltrami_eigen(&empty, 10, &EigenParams::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("no triangle with area"), "{err}");
    // A tiny mesh is solved densely and returns what it has.
    let tet = Mesh::new(
        vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    );
    let e = eig(&lap(&tet), 100);
    assert!(e.info.dense);
    assert_eq!(e.values.len(), 4);
    assert!(e.values[0].abs() < 1e-12 && e.values[1] > 0.0);
}
