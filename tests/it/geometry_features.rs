//! The features of a real textured scan in one call, their Parquet table,
//! determinism, and the recipe form of the parameters.

use crate::common;

use arrow::array::{Array, BooleanArray, Float32Array, Float64Array, UInt32Array};
use facecorpus::geometry::features::{compute_features, feature_table, FeatureParams};
use facecorpus::io;
use facecorpus::io::parquet::write_parquet;
use facecorpus::mesh::Mesh;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

fn james() -> Mesh {
    let path = common::samples().join("menpo3d/james.obj");
    io::read_mesh(&path, None, &io::ReadOptions::default()).unwrap()
}

#[test]
fn a_textured_scan_gets_every_feature_and_a_table() {
    let m = james();
    assert!(m.colors.is_some(), "james.obj is textured");
    let f = compute_features(&m, &FeatureParams::default()).unwrap();
    let n = m.n_vertices();
    let hsv = f.hsv.as_ref().unwrap();
    assert!(hsv
        .iter()
        .all(|c| (0.0..1.0).contains(&c[0]) && (0.0..=1.0).contains(&c[1])));
    // Skin is orange-red: hue below 0.15 (54°) or above 0.9 for most vertices.
    let skin = hsv.iter().filter(|c| c[0] < 0.15 || c[0] > 0.9).count();
    assert!(skin * 10 > 8 * n, "{skin} of {n} skin-coloured");
    let h = f.hks.as_ref().unwrap();
    assert_eq!(h.times.len(), 100);
    assert_eq!(f.eigenvalues.len(), 100);
    let dir = common::tempdir("geometry-features");
    let path = dir.join("james.features.parquet");
    write_parquet(&path, [feature_table(&f).batch()]).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&path).unwrap())
        .unwrap()
        .build()
        .unwrap();
    let batches: Vec<_> = reader.map(|b| b.unwrap()).collect();
    let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
    assert_eq!(rows, n);
    let b = &batches[0];
    let names: Vec<String> = b
        .schema()
        .fields()
        .iter()
        .map(|x| x.name().clone())
        .collect();
    let mut expect: Vec<String> = [
        "vertex",
        "nx",
        "ny",
        "nz",
        "k1",
        "k2",
        "gaussian",
        "mean",
        "shape_index",
        "hue",
        "saturation",
        "value",
        "boundary",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    expect.extend((0..100).map(|s| format!("hks_{s:03}")));
    assert_eq!(names, expect);
    let col = |name: &str| b.column(b.schema().index_of(name).unwrap()).clone();
    let vertex = col("vertex");
    let vertex = vertex.as_any().downcast_ref::<UInt32Array>().unwrap();
    assert_eq!(vertex.value(7), 7);
    let k1 = col("k1");
    let k1 = k1.as_any().downcast_ref::<Float32Array>().unwrap();
    assert_eq!(k1.value(123), f.k1[123] as f32);
    let hue = col("hue");
    let hue = hue.as_any().downcast_ref::<Float64Array>().unwrap();
    assert_eq!(hue.null_count(), 0);
    assert_eq!(hue.value(5), hsv[5][0]);
    let hks = col("hks_042");
    let hks = hks.as_any().downcast_ref::<Float32Array>().unwrap();
    assert_eq!(hks.value(9), h.vertex(9)[42] as f32);
    let boundary = col("boundary");
    let boundary = boundary.as_any().downcast_ref::<BooleanArray>().unwrap();
    assert_eq!(boundary.value(0), f.boundary[0]);
    // Without colours the colour columns are null, not NaN.
    let plain = Mesh {
        colors: None,
        ..m.clone()
    };
    let local = FeatureParams {
        hks: facecorpus::geometry::hks::HksParams {
            eigenpairs: 0,
            ..Default::default()
        },
        ..FeatureParams::default()
    };
    let g = compute_features(&plain, &local).unwrap();
    assert!(g.hks.is_none() && g.hsv.is_none());
    let t = feature_table(&g).batch().unwrap();
    assert_eq!(t.num_columns(), 13);
    let hue = t.column(t.schema().index_of("hue").unwrap());
    assert_eq!(hue.null_count(), n);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn features_are_the_same_bytes_for_any_thread_count_and_read_back() {
    let m = james();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| compute_features(&m, &FeatureParams::default()).unwrap())
    };
    let f = run(1);
    let a = postcard::to_stdvec(&f).unwrap();
    let b = postcard::to_stdvec(&run(2)).unwrap();
    assert_eq!(a, b);
    // The stage cache stores features in this encoding: they must read
    // back (james is small enough to be solved exactly, so its eigensolver
    // statistics say 0 simplified vertices: a field left out when 0 would
    // not decode).
    assert_eq!(f.report.eigen.unwrap().coarse_vertices, 0);
    let back: facecorpus::geometry::features::VertexFeatures = postcard::from_bytes(&a).unwrap();
    assert_eq!(back, f);
}

#[test]
fn parameters_read_from_the_recipe_with_thesis_defaults() {
    let p = FeatureParams::default();
    assert_eq!(p.hks.eigenpairs, 100);
    assert_eq!(p.hks.steps, 100);
    let p: FeatureParams = toml::from_str(
        "[normals]\nweighting = \"area\"\n[hks]\nsteps = 50\nzero_modes = \"exclude\"\n\
         scaling = \"heat_trace\"\n[eigen]\ntolerance = 1e-9\n",
    )
    .unwrap();
    assert_eq!(p.hks.steps, 50);
    assert_eq!(p.hks.eigenpairs, 100);
    assert!(p.validate().is_ok());
    assert!(toml::from_str::<FeatureParams>("[hks]\nstep = 50\n").is_err());
    for (text, key) in [
        ("[hks]\nsteps = 0\n", "features.hks.steps"),
        ("[hks]\neigenpairs = 1\n", "features.hks.eigenpairs"),
        ("[eigen]\ntolerance = 0.5\n", "features.eigen.tolerance"),
        (
            "[laplacian]\nmollify = -1.0\n",
            "features.laplacian.mollify",
        ),
    ] {
        let p: FeatureParams = toml::from_str(text).unwrap();
        let e = p.validate().unwrap_err();
        assert_eq!(e.kind(), "setting", "{text}: {e}");
        let e = e.to_string();
        assert!(e.contains(key), "{text}: {e}");
    }
}

/// The spectrum through a simplified mesh (`features.eigen.coarse_vertices`,
/// 8000 by default) against the exact one (`coarse_vertices = 0`), on the 65,000-vertex synthetic face smoothed as
/// the build smooths it: eigenvalues within about 1 %, the heat-kernel
/// signatures (each on its own time grid, as the build computes them)
/// within about 1 % at the median and 2 % at the 99th percentile
/// (measured: eigenvalues +0.7 % median, HKS step 0 0.85 % / 1.4 %,
/// docs/features.md), and the same bytes for any thread count.
#[test]
fn the_spectrum_through_a_simplified_face_stays_near_the_exact_one() {
    use facecorpus::geometry::smooth::{taubin, TaubinParams};
    use facecorpus::synth::{self, SynthOptions};
    let opts = SynthOptions {
        faces: 1,
        ..SynthOptions::default()
    };
    let mut m = synth::generate_face(0, &opts).unwrap().scan;
    taubin(&mut m, &TaubinParams::default());
    let mut exact_params = FeatureParams::default();
    exact_params.eigen.coarse_vertices = 0;
    let exact = compute_features(&m, &exact_params).unwrap();
    let params = FeatureParams::default();
    assert_eq!(params.eigen.coarse_vertices, 8000, "the default");
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| compute_features(&m, &params).unwrap())
    };
    let coarse = run(2);
    assert_eq!(
        postcard::to_stdvec(&coarse).unwrap(),
        postcard::to_stdvec(&run(1)).unwrap()
    );
    let info = coarse.report.eigen.unwrap();
    assert!(
        (7000..9500).contains(&info.coarse_vertices),
        "simplified to {} vertices",
        info.coarse_vertices
    );
    let mut rel: Vec<f64> = (1..100)
        .map(|i| (coarse.eigenvalues[i] - exact.eigenvalues[i]) / exact.eigenvalues[i])
        .collect();
    rel.sort_by(f64::total_cmp);
    assert!(
        rel[0] > -1e-6,
        "an eigenvalue fell below the exact one: {}",
        rel[0]
    );
    assert!(
        rel[49] < 0.012 && rel[98] < 0.025,
        "median {} max {}",
        rel[49],
        rel[98]
    );
    let (he, hc) = (exact.hks.unwrap(), coarse.hks.unwrap());
    for s in [0usize, 9, 49] {
        let mut d: Vec<f64> = (0..m.n_vertices())
            .map(|v| ((hc.value(v, s) - he.value(v, s)) / he.value(v, s)).abs())
            .filter(|x| x.is_finite())
            .collect();
        d.sort_by(f64::total_cmp);
        let (median, p99) = (d[d.len() / 2], d[d.len() * 99 / 100]);
        assert!(
            median < 0.015 && p99 < 0.03,
            "HKS step {s}: median {median}, p99 {p99}"
        );
    }
}
