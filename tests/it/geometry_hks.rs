//! Heat-kernel signatures: the exact heat kernel of the unit sphere first,
//! then invariance to a rigid motion, consistency under subdivision, and
//! the zero-mode and heat-trace options on a real face.

use crate::common;

use facecorpus::geometry::hks::{heat_kernel_signature, heat_times, Hks, HksScaling, ZeroModes};
use facecorpus::geometry::laplacian::{cotan_laplacian, Laplacian, LaplacianParams};
use facecorpus::geometry::primitives;
use facecorpus::geometry::spectral::{laplace_beltrami_eigen, EigenParams, Eigenpairs};
use facecorpus::io;
use facecorpus::mesh::Mesh;

fn spectrum(m: &Mesh, k: usize) -> (Laplacian, Eigenpairs) {
    let lap = cotan_laplacian(&m.positions, &m.triangles, &LaplacianParams::default()).unwrap();
    let e = laplace_beltrami_eigen(&lap, k, &EigenParams::default()).unwrap();
    (lap, e)
}

fn plain(e: &Eigenpairs, times: &[f64]) -> Hks {
    heat_kernel_signature(e, times, ZeroModes::Include, HksScaling::None)
}

fn sfm_mean() -> Mesh {
    let path = common::samples().join("sfm/sfm_mean.obj");
    io::read_mesh(&path, None, &io::ReadOptions::default()).unwrap()
}

#[test]
fn thesis_times_span_the_spectrum_logarithmically() {
    let values = [0.0, 1e-12, 0.5, 2.0, 8.0];
    let t = heat_times(&values, 5).unwrap();
    let c = 4.0 * std::f64::consts::LN_10;
    assert!((t[0] - c / 8.0).abs() < 1e-15 * t[0]);
    assert!(
        (t[4] - c / 0.5).abs() < 1e-14 * t[4],
        "λ_2 is the first non-zero"
    );
    for w in t.windows(2) {
        assert!((w[1] / w[0] - 2.0).abs() < 1e-12, "ratio {}", w[1] / w[0]);
    }
    let err = heat_times(&[0.0, 0.0], 10).unwrap_err().to_string();
    assert!(err.contains("no non-zero eigenvalue"), "{err}");
}

#[test]
fn the_unit_sphere_matches_its_exact_heat_kernel() {
    // k_t(x, x) = Σ_l (2l + 1) / (4π) exp(-l(l+1) t) on the unit sphere;
    // 100 eigenpairs are exactly the degrees l = 0..9.
    let m = primitives::icosphere(5, 1.0);
    let (_, e) = spectrum(&m, 100);
    let times = heat_times(&e.values, 100).unwrap();
    let h = plain(&e, &times);
    for (s, &t) in times.iter().enumerate() {
        let exact: f64 = (0..10)
            .map(|l| {
                (2 * l + 1) as f64 / (4.0 * std::f64::consts::PI)
                    * (-((l * (l + 1)) as f64) * t).exp()
            })
            .sum();
        let worst = (0..m.n_vertices())
            .map(|v| (h.vertex(v)[s] / exact - 1.0).abs())
            .fold(0.0, f64::max);
        // Measured 2.0e-3 at the first time (λ_100 is 0.8 % low), less later.
        assert!(worst < 5e-3, "t = {t}: {worst}");
    }
}

#[test]
fn a_rigid_motion_leaves_the_signature_unchanged() {
    let m = sfm_mean();
    let (_, a) = spectrum(&m, 100);
    let (s, c) = 0.7f64.sin_cos();
    let moved = Mesh {
        positions: m
            .positions
            .iter()
            .map(|p| {
                [
                    c * p[0] - s * p[2] + 30.0,
                    p[1] - 200.0,
                    s * p[0] + c * p[2] + 5.0,
                ]
            })
            .collect(),
        ..m.clone()
    };
    let (_, b) = spectrum(&moved, 100);
    let times = heat_times(&a.values, 100).unwrap();
    let (ha, hb) = (plain(&a, &times), plain(&b, &times));
    let worst = ha
        .values
        .iter()
        .zip(&hb.values)
        .map(|(x, y)| (x - y).abs() / x.abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-8, "{worst}");
    let tb = heat_times(&b.values, 100).unwrap();
    for (x, y) in times.iter().zip(&tb) {
        assert!((x - y).abs() < 1e-9 * x);
    }
}

#[test]
fn a_finer_subdivision_gives_the_same_signature() {
    // Linear subdivision keeps the surface and the original vertices
    // (first in the fine mesh); compare at the coarse mesh's times.
    let m = sfm_mean();
    let fine = primitives::subdivide(&m);
    let (_, ec) = spectrum(&m, 100);
    let (_, ef) = spectrum(&fine, 100);
    let times = heat_times(&ec.values, 100).unwrap();
    let (hc, hf) = (plain(&ec, &times), plain(&ef, &times));
    for (s, &t) in times.iter().enumerate() {
        let mut rel: Vec<f64> = (0..m.n_vertices())
            .map(|v| (hc.vertex(v)[s] - hf.vertex(v)[s]).abs() / hc.vertex(v)[s])
            .collect();
        rel.sort_by(f64::total_cmp);
        let (median, worst) = (rel[rel.len() / 2], rel[rel.len() - 1]);
        // Measured at the first time: median 0.24 %, worst 2.1 % (the
        // 100th eigenvalue moves 3.6 % under subdivision); far less later.
        assert!(
            median < 0.01 && worst < 0.05,
            "t = {t}: median {median}, worst {worst}"
        );
    }
}

#[test]
fn zero_modes_and_heat_trace_scaling() {
    let m = sfm_mean();
    let (lap, e) = spectrum(&m, 100);
    let times = heat_times(&e.values, 20).unwrap();
    let inc = plain(&e, &times);
    let exc = heat_kernel_signature(&e, &times, ZeroModes::Exclude, HksScaling::None);
    // One connected component: the constant mode adds 1 / area everywhere.
    let area = m.area();
    for (a, b) in inc.values.iter().zip(&exc.values) {
        assert!((a - b - 1.0 / area).abs() < 1e-9 / area);
        assert!(*b > 0.0);
    }
    // Scaled by the heat trace, the M-weighted sum over vertices is 1 at
    // every time (each eigenvector has unit M-norm).
    for zero in [ZeroModes::Include, ZeroModes::Exclude] {
        let sc = heat_kernel_signature(&e, &times, zero, HksScaling::HeatTrace);
        for s in 0..times.len() {
            let total: f64 = (0..m.n_vertices())
                .map(|v| lap.mass[v] * sc.vertex(v)[s])
                .sum();
            assert!((total - 1.0).abs() < 1e-9, "{zero:?} t[{s}]: {total}");
        }
    }
    // Heat decays: every signature decreases with time.
    for v in 0..m.n_vertices() {
        assert!(inc.vertex(v).windows(2).all(|w| w[1] <= w[0]));
    }
}
