//! Geometry features on a BJUT-size scan, one thread.
//!
//! `cargo bench --bench geometry -- [--repeat N] [--mesh PATH | --sphere]
//! [--taubin] [--export DIR] [--eigen-only] [--coarse V] [--block B]
//! [--subspace M] [--tol T]`
//! times, on the 65,000-vertex synthetic face `synth::generate_face(0, ..)`
//! (or on the mesh at PATH): orientation, normals and curvature; the
//! cotangent Laplacian's assembly; the 100 smallest eigenpairs; the
//! heat-kernel signatures (100 times); spike removal; and the whole
//! `compute_features` call. It prints the median over the repeats, the
//! eigensolver's statistics and accuracy, and the peak resident memory of
//! the feature computation. Nothing is asserted.
//!
//! `--sphere` takes an icosphere of radius 100 (40,962 vertices) instead;
//! `--taubin` smooths the mesh first as the build does (the default
//! `[smooth]`). `--coarse V` times the eigenpairs through a mesh
//! simplified to about V vertices (`features.eigen.coarse_vertices`)
//! against the exact ones and prints the eigenvalues' and the heat-kernel
//! signatures' relative differences (docs/features.md).
//!
//! With `--export DIR` it also writes the stiffness matrix (COO triplets),
//! the mass diagonal, its eigenvalues, its shift and its eigensolver time
//! as `.npy`/JSON files for `scripts/scipy_eigsh_peer.py`, which solves the
//! same problem with SciPy's ARPACK shift-invert and compares.

mod common;

use facecorpus::geometry::curvature::principal_curvatures;
use facecorpus::geometry::features::{compute_features, FeatureParams};
use facecorpus::geometry::hks::{heat_kernel_signature, heat_times, HksScaling, ZeroModes};
use facecorpus::geometry::laplacian::{cotan_laplacian, LaplacianParams};
use facecorpus::geometry::normals::{orient, vertex_normals, NormalParams};
use facecorpus::geometry::spectral::{
    laplace_beltrami_eigen, m_orthonormality_error, operator_norm_bound, residual_norms,
    EigenParams,
};
use facecorpus::geometry::spikes::{despike, DespikeParams};
use facecorpus::geometry::topology::EdgeTopology;
use facecorpus::io;
use facecorpus::synth::{self, SynthOptions};
use std::path::Path;
use std::time::Instant;

/// Times `f` `repeat` times; returns the median in ms and the last result.
fn time<T>(repeat: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut ms = Vec::new();
    let mut out = None;
    for _ in 0..repeat {
        let t = Instant::now();
        out = Some(f());
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    (common::median(ms), out.unwrap())
}

/// Writes a 1-D little-endian NumPy array (format 1.0).
fn write_npy<T: Copy>(path: &Path, descr: &str, data: &[T], to_le: impl Fn(T) -> [u8; 8]) {
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({},), }}",
        data.len()
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for &x in data {
        bytes.extend_from_slice(&to_le(x));
    }
    std::fs::write(path, bytes).unwrap();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| common::arg(&args, k);
    let repeat: usize = get("--repeat").map_or(3, |v| v.parse().unwrap());
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()
        .unwrap();
    let mesh = bench_mesh(&args);
    println!(
        "mesh: {} vertices, {} triangles; {repeat} repeats, 1 thread",
        mesh.n_vertices(),
        mesh.n_triangles()
    );
    // Peak memory from here on (Linux: writing 5 resets VmHWM).
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    let rss0 = common::status_mib("VmRSS:");

    let np = NormalParams::default();
    let (ms_curv, curv) = time(repeat.max(5), || {
        let topo = EdgeTopology::new(mesh.n_vertices(), &mesh.triangles);
        let (tris, _) = orient(&mesh.positions, &mesh.triangles, &topo, np.orientation);
        let n = vertex_normals(&mesh.positions, &tris, np.weighting);
        principal_curvatures(&mesh.positions, &tris, &n.normals)
    });
    let (ms_lap, lap) = time(repeat.max(5), || {
        cotan_laplacian(
            &mesh.positions,
            &mesh.triangles,
            &LaplacianParams::default(),
        )
        .unwrap()
    });
    let ep = EigenParams {
        block_size: get("--block")
            .map_or(EigenParams::default().block_size, |v| v.parse().unwrap()),
        subspace: get("--subspace").map_or(0, |v| v.parse().unwrap()),
        tolerance: get("--tol").map_or(EigenParams::default().tolerance, |v| v.parse().unwrap()),
        ..EigenParams::default()
    };
    let (ms_eig, eig) = time(repeat, || laplace_beltrami_eigen(&lap, 100, &ep).unwrap());
    if let Some(target) = get("--coarse") {
        compare_coarse(
            &mesh,
            &lap,
            &eig,
            ms_eig,
            target.parse().unwrap(),
            &ep,
            repeat,
        );
        return;
    }
    if args.iter().any(|a| a == "--eigen-only") {
        let r = residual_norms(&lap, &eig);
        println!(
            "100 eigenpairs: {ms_eig:.1} ms, worst residual {:.2e}, {:?}",
            r.iter().copied().fold(0.0, f64::max),
            eig.info
        );
        return;
    }
    let times = heat_times(&eig.values, 100).unwrap();
    let (ms_hks, hks) = time(repeat.max(5), || {
        heat_kernel_signature(&eig, &times, ZeroModes::Include, HksScaling::None)
    });
    let (ms_despike, report) = time(repeat, || {
        let mut m = mesh.clone();
        despike(&mut m, &DespikeParams::default())
    });
    let (ms_all, _) = time(repeat, || {
        compute_features(&mesh, &FeatureParams::default()).unwrap()
    });
    let peak = common::status_mib("VmHWM:");

    let r = residual_norms(&lap, &eig);
    let worst = r.iter().copied().fold(0.0, f64::max);
    println!(
        "orientation + normals + curvature: {ms_curv:8.1} ms   (target < 50; {} undefined)",
        curv.undefined
    );
    println!("Laplacian assembly:                {ms_lap:8.1} ms   (target < 30)");
    println!("100 eigenpairs:                    {ms_eig:8.1} ms   (target < 2000)");
    println!(
        "HKS, 100 times:                    {ms_hks:8.1} ms   (target < 200; {} values)",
        hks.values.len()
    );
    println!(
        "spike removal (5 rounds max):      {ms_despike:8.1} ms   ({} vertices moved)",
        report.moved_vertices
    );
    println!("compute_features (all of it):      {ms_all:8.1} ms");
    println!(
        "peak resident memory: {peak:.0} MiB (of which {rss0:.0} MiB before the features)   (target < 1024)"
    );
    println!(
        "eigensolver: {:?}\n  λ_1 = {:.3e}, λ_2 = {:.6e}, λ_100 = {:.6e}; worst residual {worst:.2e} \
         (backward error {:.1e}); M-orthonormality error {:.1e}",
        eig.info,
        eig.values[0],
        eig.values[1],
        eig.values[99],
        worst / operator_norm_bound(&lap),
        m_orthonormality_error(&lap, &eig)
    );
    if let Some(dir) = get("--export") {
        export(Path::new(&dir), &lap, &eig, ms_eig, &ep);
    }
}

/// The mesh measured: `--mesh FILE`, else the first synthetic face;
/// `--sphere` swaps in an icosphere, `--taubin` smooths it first.
fn bench_mesh(args: &[String]) -> facecorpus::Mesh {
    let mut mesh = match common::arg(args, "--mesh") {
        Some(p) => io::read_mesh(Path::new(&p), None, &io::ReadOptions::default()).unwrap(),
        None => {
            let opts = SynthOptions {
                faces: 1,
                ..SynthOptions::default()
            };
            synth::generate_face(0, &opts).unwrap().scan
        }
    };
    if args.iter().any(|a| a == "--sphere") {
        mesh = facecorpus::geometry::primitives::icosphere(6, 100.0);
    }
    if args.iter().any(|a| a == "--taubin") {
        facecorpus::geometry::smooth::taubin(&mut mesh, &Default::default());
    }
    mesh
}

/// `--export DIR`: the problem the solver sees (vertices with mass only,
/// since a scan's isolated vertices would make M singular) and our
/// eigenvalues, as NumPy files for the SciPy peer.
fn export(
    dir: &Path,
    lap: &facecorpus::geometry::laplacian::Laplacian,
    eig: &facecorpus::geometry::spectral::Eigenpairs,
    ms_eig: f64,
    ep: &EigenParams,
) {
    std::fs::create_dir_all(dir).unwrap();
    // The problem the solver sees: vertices with mass only (a scan's
    // isolated vertices would make M singular).
    let mut map = vec![-1i64; lap.n()];
    let mut mass = Vec::new();
    for (slot, &mv) in map.iter_mut().zip(&lap.mass) {
        if mv > 0.0 {
            *slot = mass.len() as i64;
            mass.push(mv);
        }
    }
    let trip: Vec<(i64, i64, f64)> = lap
        .triplets()
        .into_iter()
        .filter(|t| map[t.0] >= 0 && map[t.1] >= 0)
        .map(|t| (map[t.0], map[t.1], t.2))
        .collect();
    let le_i = |x: i64| x.to_le_bytes();
    let le_f = |x: f64| x.to_le_bytes();
    let rows: Vec<i64> = trip.iter().map(|t| t.0).collect();
    let cols: Vec<i64> = trip.iter().map(|t| t.1).collect();
    let vals: Vec<f64> = trip.iter().map(|t| t.2).collect();
    write_npy(&dir.join("L_rows.npy"), "<i8", &rows, le_i);
    write_npy(&dir.join("L_cols.npy"), "<i8", &cols, le_i);
    write_npy(&dir.join("L_vals.npy"), "<f8", &vals, le_f);
    write_npy(&dir.join("M_diag.npy"), "<f8", &mass, le_f);
    write_npy(&dir.join("eigenvalues.npy"), "<f8", &eig.values, le_f);
    let meta = format!(
        "{{\"n\": {}, \"sigma\": {:e}, \"eigen_ms\": {ms_eig:.1}, \"tolerance\": {:e}, \
         \"block_size\": {}, \"applications\": {}}}\n",
        mass.len(),
        eig.info.sigma,
        ep.tolerance,
        ep.block_size,
        eig.info.applications
    );
    std::fs::write(dir.join("ours.json"), meta).unwrap();
    println!("exported L, M and eigenvalues to {}", dir.display());
}

/// `--coarse N`: the eigenpairs through a simplified mesh of about N
/// vertices against the exact ones: time, eigenvalues and the heat-kernel
/// signatures (each on its own time grid, as the build computes them).
fn compare_coarse(
    mesh: &facecorpus::mesh::Mesh,
    lap: &facecorpus::geometry::laplacian::Laplacian,
    exact: &facecorpus::geometry::spectral::Eigenpairs,
    ms_exact: f64,
    target: usize,
    ep: &EigenParams,
    repeat: usize,
) {
    use facecorpus::geometry::coarse::coarse_eigen;
    let (ms, (eig, info)) = time(repeat, || {
        coarse_eigen(
            &mesh.positions,
            &mesh.triangles,
            lap,
            100,
            target,
            &LaplacianParams::default(),
            ep,
        )
        .unwrap()
    });
    println!("exact: {ms_exact:.1} ms; coarse ({info:?}): {ms:.1} ms");
    let mut rel: Vec<f64> = (1..100)
        .map(|i| (eig.values[i] - exact.values[i]) / exact.values[i])
        .collect();
    println!(
        "eigenvalues 2..100 relative error: λ_2 {:+.3} %, λ_10 {:+.3} %, λ_50 {:+.3} %, λ_100 {:+.3} %",
        100.0 * rel[0],
        100.0 * rel[8],
        100.0 * rel[48],
        100.0 * rel[98]
    );
    rel.sort_by(f64::total_cmp);
    println!(
        "  median {:+.3} %, min {:+.3} %, max {:+.3} %",
        100.0 * rel[49],
        100.0 * rel[0],
        100.0 * rel[98]
    );
    let t_exact = heat_times(&exact.values, 100).unwrap();
    let t_coarse = heat_times(&eig.values, 100).unwrap();
    let h_exact = heat_kernel_signature(exact, &t_exact, ZeroModes::Include, HksScaling::None);
    let h_coarse = heat_kernel_signature(&eig, &t_coarse, ZeroModes::Include, HksScaling::None);
    for s in [0usize, 2, 9, 29, 49, 99] {
        let mut d: Vec<f64> = (0..mesh.n_vertices())
            .filter(|&v| lap.mass[v] > 0.0)
            .map(|v| {
                let a = h_exact.value(v, s);
                ((h_coarse.value(v, s) - a) / a).abs()
            })
            .collect();
        d.sort_by(f64::total_cmp);
        let q = |f: f64| d[((d.len() - 1) as f64 * f) as usize];
        println!(
            "HKS step {s:3}: |relative difference| median {:.2} %, p90 {:.2} %, p99 {:.2} %, max {:.2} %",
            100.0 * q(0.5),
            100.0 * q(0.9),
            100.0 * q(0.99),
            100.0 * q(1.0)
        );
    }
}
