//! The build end to end: the demo recipe, rebuilds, incremental growth,
//! parameter changes, thread-count determinism and bad input.

use crate::common;

use arrow::array::Array;
use facecorpus::landmarks::{LandmarkName, Landmarks};
use facecorpus::pipeline::{self, BuildOptions, BuildSummary};
use facecorpus::recipe::Plan;
use facecorpus::synth::{self, SynthOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Blake3 of every file the manifest lists, plus the manifest itself.
fn corpus_bytes(out: &Path) -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut h = BTreeMap::new();
    h.insert(
        "manifest.json".to_string(),
        blake3::hash(text.as_bytes()).to_hex().to_string(),
    );
    for f in m["files"].as_array().unwrap() {
        let p = f["path"].as_str().unwrap();
        let b = std::fs::read(out.join(p)).unwrap();
        assert_eq!(
            blake3::hash(&b).to_hex().as_str(),
            f["blake3"].as_str().unwrap(),
            "{p}"
        );
        h.insert(p.to_string(), f["blake3"].as_str().unwrap().to_string());
    }
    h
}

fn small() -> SynthOptions {
    SynthOptions {
        faces: 4,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 5,
        ..Default::default()
    }
}

/// A folder-mode recipe over `scans` (with the synthetic reference there),
/// with the scans' landmark files (detection has its own tests in
/// `tests/detect.rs`).
fn folder_recipe(dir: &Path, extra: &str) -> PathBuf {
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        format!(
            "[corpus]\nname = \"t\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\ntruth = \"{{stem}}.truth.off\"\n\n[reference]\nmesh = \"scans/reference.off\"\n\n[landmarks]\nsource = \"file\"\n{extra}"
        ),
    )
    .unwrap();
    r
}

fn build(recipe: &Path, threads: Option<usize>) -> BuildSummary {
    let plan = Plan::load(recipe).unwrap();
    pipeline::build(
        &plan,
        &BuildOptions {
            threads,
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap()
}

/// Writes synthetic face `k` of `opts` into `dir` as the generator does.
fn write_face(dir: &Path, k: usize, opts: &SynthOptions) {
    let f = synth::generate_face(k, opts).unwrap();
    synth::write_face(dir, &synth::face_name(k), &f).unwrap();
}

#[test]
fn demo_recipe_builds_then_rebuilds_identically_then_grows_by_one_face() {
    let dir = common::tempdir("demo");
    std::fs::create_dir_all(dir.join("recipes")).unwrap();
    let recipe = dir.join("recipes/demo.toml");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/demo.toml"),
        &recipe,
    )
    .unwrap();
    let out = dir.join("demo-corpus");

    let s = build(&recipe, None);
    assert_eq!(
        (s.computed, s.reused, s.rejected.len(), s.faces_ok),
        (24, 0, 0, 24),
        "{:?}",
        s.rejected
    );
    let first = corpus_bytes(&out);
    assert!(first.contains_key("average.off") && first.contains_key("meshes/face_023.off"));
    the_shape_model_is_that_of_the_published_train_faces(&out);

    // Nothing changed: nothing computed, the same bytes.
    let s = build(&recipe, None);
    assert_eq!((s.computed, s.reused), (0, 24));
    assert!(s.stage_runs.is_empty());
    assert_eq!(corpus_bytes(&out), first);

    // One more scan: only that face is computed.
    let plan = Plan::load(&recipe).unwrap();
    let opts = SynthOptions {
        faces: 25,
        scan_vertices: plan.synth.scan_vertices,
        reference_vertices: plan.synth.reference_vertices,
        seed: plan.synth.seed,
        ..Default::default()
    };
    write_face(&out.join("synth"), 24, &opts);
    let s = build(&recipe, None);
    assert_eq!((s.computed, s.reused, s.faces_ok), (1, 24, 25));
    let grown = corpus_bytes(&out);
    for (k, v) in &first {
        if k.starts_with("meshes/") {
            assert_eq!(grown.get(k), Some(v), "{k} changed when a face was added");
        }
    }
    assert!(grown.contains_key("meshes/face_024.off"));

    // The corpus is accurate on its own ground truth.
    let faces = facecorpus_faces_truth(&out);
    let mean: f64 = faces.iter().sum::<f64>() / faces.len() as f64;
    println!(
        "demo: mean correspondence error {mean:.2} mm over {} faces",
        faces.len()
    );
    assert!(mean < 3.0, "mean correspondence error {mean:.2} mm");
}

/// The corpus's shape model, read back from its files, is the model of
/// its train split's published meshes (as anyone can rebuild it), its
/// components are orthonormal, and its quality curves run as they must.
fn the_shape_model_is_that_of_the_published_train_faces(out: &Path) {
    use facecorpus::shape_model::{fit, ModelParams};
    let arrays: BTreeMap<String, facecorpus::io::npy::NpyArray> =
        facecorpus::io::npz::read(&out.join("model/shape-model.npz"))
            .unwrap()
            .into_iter()
            .collect();
    let (info, rows) = facecorpus::release::read::model(out).unwrap().unwrap();
    let (nv, k) = (info.vertices, info.components);
    assert_eq!(arrays["mean"].shape, vec![nv, 3]);
    assert_eq!(arrays["components"].shape, vec![k, nv, 3]);
    assert_eq!(arrays["variances"].shape, vec![k]);
    assert!(arrays["triangles"].data.iter().all(|&t| (t as usize) < nv));
    // The face regions only: fewer vertices than the reference.
    let reference =
        facecorpus::io::read_mesh(&out.join("reference.off"), None, &Default::default()).unwrap();
    assert!(nv > 1000 && nv < reference.n_vertices(), "{nv}");
    let u = &arrays["components"].data;
    for a in 0..k {
        for b in 0..k {
            let d: f64 = (0..3 * nv)
                .map(|i| u[a * 3 * nv + i] * u[b * 3 * nv + i])
                .sum();
            assert!(
                (d - if a == b { 1.0 } else { 0.0 }).abs() < 1e-4,
                "{a} {b} {d}"
            );
        }
    }
    // The train faces of faces.parquet, read from their meshes.
    let corpus = facecorpus::release::read::Corpus::read(out).unwrap();
    let train: Vec<&String> = corpus
        .ok_faces()
        .filter(|f| f.split == "train")
        .map(|f| &f.face)
        .collect();
    assert_eq!(info.train_faces.iter().collect::<Vec<_>>(), train);
    assert_eq!(info.components, train.len() - 1);
    let vertices: Vec<usize> = arrays["vertices"]
        .data
        .iter()
        .map(|&v| v as usize)
        .collect();
    let shapes: Vec<Vec<[f64; 3]>> = train
        .iter()
        .map(|id| {
            let m = facecorpus::io::read_mesh(
                &out.join(format!("meshes/{id}.off")),
                None,
                &Default::default(),
            )
            .unwrap();
            vertices.iter().map(|&v| m.positions[v]).collect()
        })
        .collect();
    let anchor: Vec<[f64; 3]> = vertices.iter().map(|&v| reference.positions[v]).collect();
    let p = ModelParams::default();
    let again = fit(&shapes, &anchor, p.alignment, p.max_components)
        .unwrap()
        .model;
    for (i, (a, b)) in again
        .variances
        .iter()
        .zip(&arrays["variances"].data)
        .enumerate()
    {
        assert!((a - b).abs() < 1e-3 * b, "variance {i}: {a} against {b}");
    }
    // Compactness rises to 1; the test faces' error falls with every
    // component (nested projections); the mean is the k = 0 row.
    assert_eq!(rows.len(), k + 1);
    assert!(rows.windows(2).all(|w| w[1].explained >= w[0].explained));
    assert!((rows[k].explained - 1.0).abs() < 1e-9);
    assert_eq!(info.generalisation.method, "test split");
    let g: Vec<f64> = rows
        .iter()
        .map(|r| r.generalisation_mean_mm.unwrap())
        .collect();
    assert!(g.windows(2).all(|w| w[1] <= w[0] + 1e-12), "{g:?}");
    assert!(g[k] < 0.5 * g[0], "{g:?}");
    // Specificity at 0 is the mean's distance to its nearest train face.
    assert!(rows[0].specificity_mean_mm.unwrap() > 0.0);
    println!(
        "demo shape model: {} components over {nv} vertices; generalisation {:.2} mm (mean) to {:.2} mm ({k} components)",
        k, g[0], g[k]
    );
}

/// The final truth error of every face, read back from the registered meshes.
fn facecorpus_faces_truth(out: &Path) -> Vec<f64> {
    let synth = out.join("synth");
    let mut errs = Vec::new();
    for e in std::fs::read_dir(out.join("meshes")).unwrap() {
        let p = e.unwrap().path();
        let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
        let reg = facecorpus::io::read_mesh(&p, None, &Default::default()).unwrap();
        let truth = facecorpus::io::read_mesh(
            &synth.join(format!("{stem}.truth.off")),
            None,
            &Default::default(),
        )
        .unwrap();
        let scan = facecorpus::io::read_mesh(
            &synth.join(format!("{stem}.txt")),
            None,
            &Default::default(),
        )
        .unwrap();
        let idx = facecorpus::geometry::spatial::SurfaceIndex::new(&scan).unwrap();
        let cov = facecorpus::measure::covered(&truth.positions, &idx, 2.0);
        let e = facecorpus::measure::correspondence_errors(&reg.positions, &truth.positions, &cov);
        errs.push(e.iter().sum::<f64>() / e.len() as f64);
    }
    errs
}

#[test]
fn same_bytes_whatever_the_thread_count() {
    // The default split, and every face in the train split (a shape model
    // of 4 faces; with the default split 4 faces have too few train faces).
    for (name, extra, model) in [
        ("split", "", false),
        ("model", "\n[split]\ntest_fraction = 0.0\n", true),
    ] {
        let mut hashes = Vec::new();
        for threads in [1, 2] {
            let dir = common::tempdir(&format!("threads{threads}-{name}"));
            synth::write_dataset(&dir.join("scans"), &small()).unwrap();
            let r = folder_recipe(&dir, extra);
            let s = build(&r, Some(threads));
            assert_eq!(s.faces_ok, 4);
            let h = corpus_bytes(&dir.join("out"));
            assert_eq!(h.contains_key("model/shape-model.npz"), model, "{h:?}");
            hashes.push(h);
        }
        assert_eq!(hashes[0], hashes[1], "{name}");
    }
}

#[test]
fn a_damaged_cache_entry_is_recomputed_with_a_warning_not_published() {
    let dir = common::tempdir("cache-damage");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let r = folder_recipe(&dir, "");
    build(&r, None);
    let first = corpus_bytes(&dir.join("out"));
    // One flipped byte in the middle of a registered face's positions.
    let reg = dir.join("out/.cache/register");
    let entry = std::fs::read_dir(&reg)
        .unwrap()
        .map(|e| e.unwrap().path())
        .min()
        .unwrap();
    let mut bytes = std::fs::read(&entry).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    std::fs::write(&entry, &bytes).unwrap();
    let s = build(&r, None);
    assert_eq!((s.computed, s.reused), (1, 3), "{:?}", s.rejected);
    assert_eq!(s.stage_runs.get("icp"), Some(&1));
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    assert!(
        s.warnings[0].contains(&entry.display().to_string()) && s.warnings[0].contains("damaged"),
        "{}",
        s.warnings[0]
    );
    assert_eq!(corpus_bytes(&dir.join("out")), first);
    // The entry was rewritten whole: the next build reuses everything.
    let s = build(&r, None);
    assert_eq!((s.computed, s.reused), (0, 4));
    assert!(s.warnings.is_empty());
}

#[test]
fn changing_an_icp_parameter_reruns_only_registration() {
    let dir = common::tempdir("icp-change");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let r = folder_recipe(&dir, "");
    build(&r, None);
    // Debris of an interrupted build is cleared.
    std::fs::create_dir_all(dir.join("out/.staging/meshes")).unwrap();
    std::fs::write(dir.join("out/.staging/meshes/junk.off"), b"OFF\n").unwrap();
    let r = folder_recipe(&dir, "\n[register.icp]\niterations = 3\n");
    let s = build(&r, None);
    assert!(!dir.join("out/.staging").exists());
    assert_eq!(s.computed, 4);
    let ran: Vec<&str> = s.stage_runs.keys().map(|k| k.as_str()).collect();
    assert_eq!(ran, vec!["icp", "measure", "refit", "tps"]);
    // A smoothing change reruns smoothing and what follows, not the
    // reading and spike removal before it.
    let r = folder_recipe(
        &dir,
        "\n[register.icp]\niterations = 3\n\n[smooth]\niterations = 4\n",
    );
    let s = build(&r, None);
    let ran: Vec<&str> = s.stage_runs.keys().map(|k| k.as_str()).collect();
    // (The face check's verdict is cached after the smoothing it judges.)
    assert_eq!(
        ran,
        vec!["face_check", "icp", "measure", "refit", "smooth", "tps"]
    );
    // And a cleaning change reruns everything from ingest on.
    let r = folder_recipe(
        &dir,
        "\n[register.icp]\niterations = 3\n\n[smooth]\niterations = 4\n\n[clean]\ncomponents = \"all\"\n",
    );
    let s = build(&r, None);
    assert_eq!(s.stage_runs.get("ingest"), Some(&4));
}

#[test]
fn a_build_guided_by_another_corpus_s_model_reruns_only_registration() {
    // Corpus A (four train faces) gives the model; corpus B, over the same
    // scans, is registered with it.
    let dir = common::tempdir("guided");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let all_train = "\n[split]\ntest_fraction = 0.0\n";
    // (Every recipe is written to the same file: write it before each build.)
    build(&folder_recipe(&dir, all_train), None);
    let model_dir = dir.join("model-a");
    std::fs::create_dir_all(&model_dir).unwrap();
    for f in ["shape-model.npz", "model.json"] {
        std::fs::copy(dir.join("out/model").join(f), model_dir.join(f)).unwrap();
    }
    let plain = corpus_bytes(&dir.join("out"));
    let guided = format!("{all_train}\n[register.prior]\nmodel = \"model-a\"\n");
    let s = build(&folder_recipe(&dir, &guided), None);
    let ran: Vec<&str> = s.stage_runs.keys().map(|k| k.as_str()).collect();
    assert_eq!(ran, vec!["icp", "measure", "prior", "refit", "tps"]);
    assert!(
        s.warnings.iter().any(|w| w.contains("3 components")),
        "{:?}",
        s.warnings
    );
    let out = dir.join("out");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let prior = &m["parameters"]["register"]["prior"];
    assert_eq!(prior["model"], "shape-model.npz", "{m}");
    assert_eq!(
        prior["model_blake3"].as_str().unwrap(),
        blake3::hash(&std::fs::read(model_dir.join("shape-model.npz")).unwrap())
            .to_hex()
            .as_str()
    );
    let guided_bytes = corpus_bytes(&out);
    assert_ne!(
        guided_bytes["meshes/face_000.off"],
        plain["meshes/face_000.off"]
    );
    // The steps name the model's fit.
    let t = facecorpus::release::read::Columns::read(&out.join("iterations.parquet"), &[]).unwrap();
    let phases = t.str("phase").unwrap();
    assert!(phases.iter().any(|p| p.as_deref() == Some("prior")));
    // Rebuilt: nothing computed, the same bytes.
    let s = build(&folder_recipe(&dir, &guided), None);
    assert_eq!(s.computed, 0);
    assert_eq!(corpus_bytes(&out), guided_bytes);
    // Other fit settings, or another model: the registrations run again.
    let one_fewer = format!("{guided}components = 1\n");
    let s = build(&folder_recipe(&dir, &one_fewer), None);
    assert_eq!(s.computed, 4);
    std::fs::copy(
        dir.join("out/model/shape-model.npz"),
        model_dir.join("shape-model.npz"),
    )
    .unwrap();
    let s = build(&folder_recipe(&dir, &guided), None);
    assert_eq!(s.computed, 4, "a changed model must rerun the registration");
    // Without the section the plain corpus comes back byte for byte, from
    // the cache.
    let s = build(&folder_recipe(&dir, all_train), None);
    assert_eq!(s.computed, 0);
    assert_eq!(corpus_bytes(&out), plain);

    // A model inside the recipe's own output, and none at all, are refused
    // by name.
    for (model, needle) in [
        ("out", "inside this recipe's output"),
        ("nowhere", "no shape model there"),
    ] {
        let r = folder_recipe(
            &dir,
            &format!("{all_train}\n[register.prior]\nmodel = \"{model}\"\n"),
        );
        let e = Plan::load(&r).err().unwrap().to_string();
        assert!(
            e.contains("register.prior.model") && e.contains(needle),
            "{e}"
        );
    }
    let r = folder_recipe(&dir, "\n[register.prior]\nnoise_mm = 1.0\n");
    let e = Plan::load(&r).err().unwrap().to_string();
    assert!(e.contains("register.prior.model"), "{e}");
}

#[test]
fn despike_and_features_are_cached_stages_and_features_export_to_parquet() {
    let dir = common::tempdir("despike-features");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let r = folder_recipe(&dir, "");
    let s = build(&r, None);
    // Features run only when something uses them.
    assert!(s.stage_runs.contains_key("despike"));
    assert!(!s.stage_runs.contains_key("features"));
    // A spike-removal change reruns the stages up to it (reading,
    // cleaning, normalising and spike removal share one cache entry), the
    // smoothing after it and registration.
    let r = folder_recipe(&dir, "\n[despike]\nmin_height_mm = 2.0\n");
    let s = build(&r, None);
    let ran: Vec<&str> = s.stage_runs.keys().map(|k| k.as_str()).collect();
    assert_eq!(
        ran,
        vec![
            "clean",
            "despike",
            "face_check",
            "icp",
            "ingest",
            "measure",
            "normalise",
            "refit",
            "smooth",
            "tps"
        ]
    );
    // Exporting the features runs the features stage only, and writes one
    // table per face, listed in the manifest.
    let extra = "\n[despike]\nmin_height_mm = 2.0\n\n[features]\nexport = true\n[features.hks]\neigenpairs = 12\nsteps = 6\n";
    let r = folder_recipe(&dir, extra);
    let s = build(&r, None);
    let ran: Vec<&str> = s.stage_runs.keys().map(|k| k.as_str()).collect();
    assert_eq!(ran, vec!["features"]);
    let out = dir.join("out");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let listed: Vec<String> = manifest["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["path"].as_str().unwrap().to_string())
        .filter(|p| p.starts_with("features/"))
        .collect();
    assert_eq!(listed.len(), 4, "{listed:?}");
    let file = std::fs::File::open(out.join(&listed[0])).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut rows = 0;
    let mut names = Vec::new();
    for b in reader {
        let b = b.unwrap();
        rows += b.num_rows();
        names = b
            .schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect();
        // Every HKS column is finite (all steps kept for the export).
        for n in names.iter().filter(|n| n.starts_with("hks_")) {
            let c = b.column_by_name(n).unwrap();
            let c = c
                .as_any()
                .downcast_ref::<arrow::array::Float32Array>()
                .unwrap();
            assert!(c.values().iter().all(|v| v.is_finite() && *v > 0.0), "{n}");
        }
    }
    let faces = read_faces_u32(&out, "clean_vertices");
    assert_eq!(rows as u32, faces[0]);
    for n in [
        "vertex",
        "k1",
        "k2",
        "gaussian",
        "shape_index",
        "hue",
        "boundary",
        "hks_005",
    ] {
        assert!(names.iter().any(|x| x == n), "{n} missing from {names:?}");
    }
    assert!(!names.iter().any(|x| x == "hks_006"));
    // The face rows say what spike removal did.
    let moved = read_faces_u32(&out, "despike_moved_vertices");
    assert!(moved.iter().all(|&m| m > 0), "{moved:?}");
    // Turning the export off removes the tables; nothing is recomputed.
    let r = folder_recipe(&dir, "\n[despike]\nmin_height_mm = 2.0\n");
    let s = build(&r, None);
    assert!(s.stage_runs.is_empty());
    assert!(std::fs::read_dir(out.join("features")).map_or(true, |mut d| d.next().is_none()));
}

#[test]
fn sfm_mode_rescans_the_model_and_registers_against_its_truth() {
    let dir = common::tempdir("sfm-mode");
    let model = common::samples().join("sfm");
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        format!(
            "[corpus]\nname = \"s\"\noutput = \"out\"\n[input]\nmode = \"sfm\"\nglob = \"sfm_???.off\"\ntruth = \"{{stem}}.truth.off\"\n[input.sfm]\nmodel = \"{}\"\nfaces = 3\nscan_vertices = 8000\nexpression_fraction = 0.5\n[landmarks]\nsource = \"file\"\n",
            model.display()
        ),
    )
    .unwrap();
    let s = build(&r, None);
    assert_eq!((s.faces_ok, s.rejected.len()), (3, 0), "{:?}", s.rejected);
    let out = dir.join("out");
    // The truth is the model face (the reference's topology), and the
    // registration lands within a few mm of it.
    let reference =
        facecorpus::io::read_mesh(&out.join("sfm/reference.off"), None, &Default::default())
            .unwrap();
    assert_eq!(reference.n_vertices(), 3448);
    let lm = facecorpus::io::landmarks::read(&out.join("sfm/sfm_000.landmarks.json")).unwrap();
    assert_eq!(lm.landmarks.len(), 12);
    let errors = read_faces_f64(&out, "truth_error_mean_mm");
    assert_eq!(errors.len(), 3);
    assert!(errors.iter().all(|e| *e > 0.1 && *e < 4.0), "{errors:?}");
    // A second build regenerates nothing and computes nothing.
    let s = build(&r, None);
    assert!(s.stage_runs.is_empty());
}

/// A numeric column of `faces.parquet` as f64 (nulls as NaN).
fn read_faces_f64(out: &Path, column: &str) -> Vec<f64> {
    let file = std::fs::File::open(out.join("faces.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut v = Vec::new();
    for b in reader {
        let b = b.unwrap();
        let c = b.column_by_name(column).unwrap();
        let c = arrow::compute::cast(c, &arrow::datatypes::DataType::Float64).unwrap();
        let c = c
            .as_any()
            .downcast_ref::<arrow::array::Float64Array>()
            .unwrap();
        v.extend((0..c.len()).map(|i| if c.is_null(i) { f64::NAN } else { c.value(i) }));
    }
    v
}

/// A u32 column of `faces.parquet`.
fn read_faces_u32(out: &Path, column: &str) -> Vec<u32> {
    read_faces_f64(out, column)
        .into_iter()
        .map(|x| x as u32)
        .collect()
}

/// Bad scans next to good ones: each is rejected with its path and place,
/// the good ones are built, and what the corpus had is kept.
#[test]
fn bad_inputs_are_rejected_with_their_place_and_the_rest_is_built() {
    let dir = common::tempdir("bad");
    let scans = dir.join("scans");
    synth::write_dataset(&scans, &small()).unwrap();
    let r = folder_recipe(&dir, "");
    let s = build(&r, None);
    assert_eq!(s.faces_ok, 4);

    let good = std::fs::read_to_string(scans.join("face_000.txt")).unwrap();
    let lm = std::fs::read_to_string(scans.join("face_000.landmarks.json")).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    let vline = lines
        .iter()
        .position(|l| l.starts_with("Vertices"))
        .unwrap();
    let fline = lines.iter().position(|l| l.starts_with("Faces")).unwrap();
    let with_line = |i: usize, text: &str| {
        let mut l = lines.clone();
        l[i] = text;
        l.join("\n") + "\n"
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "face_bad_truncated",
            good.as_bytes()[..good.len() / 2].to_vec(),
            "line",
        ),
        ("face_bad_empty", Vec::new(), "expected"),
        (
            "face_bad_garbage",
            (0..5000u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
            "byte",
        ),
        (
            "face_bad_nan",
            with_line(vline + 5, "1.0 nan 2.0").into_bytes(),
            "line ",
        ),
        (
            "face_bad_index",
            with_line(fline + 3, "0 1 99999999").into_bytes(),
            "line",
        ),
        (
            "face_bad_huge",
            with_line(vline, "Vertices 4000000000").into_bytes(),
            "line",
        ),
        (
            "face_bad_unknown_landmark",
            good.clone().into_bytes(),
            "nose_tip",
        ),
        (
            "face_bad_few_landmarks",
            good.clone().into_bytes(),
            "share 2 landmark",
        ),
    ];
    for (name, bytes, _) in &cases {
        std::fs::write(scans.join(format!("{name}.txt")), bytes).unwrap();
        let l = match *name {
            "face_bad_unknown_landmark" => lm.replace("\"pronasal\"", "\"nose_tip\""),
            "face_bad_few_landmarks" => {
                "{\"units\": \"mm\", \"landmarks\": {\"pronasal\": [0, 121, 114], \"nasion\": [0, 95, 152]}}".into()
            }
            _ => lm.clone(),
        };
        std::fs::write(scans.join(format!("{name}.landmarks.json")), l).unwrap();
    }
    let s = build(&r, None);
    assert_eq!(
        s.faces_ok, 4,
        "the good faces are still built: {:?}",
        s.rejected
    );
    assert_eq!(s.reused, 4);
    for (id, why) in &s.rejected {
        println!("rejected {id}: {why}");
    }
    assert_eq!(s.rejected.len(), cases.len());
    for (name, _, needle) in &cases {
        let (_, why) = s
            .rejected
            .iter()
            .find(|(id, _)| id == name)
            .unwrap_or_else(|| panic!("{name} not rejected"));
        assert!(
            why.message.contains(&format!("{name}.")),
            "{name}: the reason names no file: {why}"
        );
        assert!(
            why.message.contains(needle),
            "{name}: expected `{needle}` in: {why}"
        );
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(m["faces_ok"], 4);
    assert_eq!(m["faces_rejected"], cases.len());
    // Each rejection's stage, as faces.parquet's reason_code gives it.
    for (id, code) in common::read_faces_str(&dir.join("out"), "reason_code") {
        let want = match id.as_str() {
            "face_bad_unknown_landmark" => Some("landmark_file"),
            "face_bad_few_landmarks" => Some("registration"),
            s if s.starts_with("face_bad_") => Some("read"),
            _ => None,
        };
        assert_eq!(code.as_deref(), want, "{id}");
    }
}

#[test]
fn strict_makes_a_rejection_fatal_and_bad_recipes_name_the_key() {
    let dir = common::tempdir("cli");
    let scans = dir.join("scans");
    synth::write_dataset(
        &scans,
        &SynthOptions {
            faces: 2,
            ..small()
        },
    )
    .unwrap();
    std::fs::write(scans.join("face_bad.txt"), b"Vertices 3\n0 0 0\n").unwrap();
    std::fs::copy(
        scans.join("face_000.landmarks.json"),
        scans.join("face_bad.landmarks.json"),
    )
    .unwrap();
    let r = folder_recipe(&dir, "");
    let exe = env!("CARGO_BIN_EXE_build-corpus");
    let run = |args: &[&str]| std::process::Command::new(exe).args(args).output().unwrap();
    let o = run(&[r.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("rejected face_bad"));
    let o = run(&[r.to_str().unwrap(), "--quiet", "--strict"]);
    assert!(!o.status.success());
    let bad = folder_recipe(&dir, "\n[register.icp]\nalpah = 0.3\n");
    let o = run(&[bad.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("alpah") && err.contains("recipe.toml"),
        "{err}"
    );
}

#[test]
fn every_shipped_recipe_parses() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        // `*.release.toml` is release metadata (schemas/release.md), not a recipe.
        if name.ends_with(".release.toml") {
            if let Err(e) = facecorpus::release::meta::parse(&p) {
                panic!("{}: {e}", p.display());
            }
        } else if name.ends_with(".toml") {
            if let Err(e) = Plan::load(&p) {
                panic!("{}: {e}", p.display());
            }
        }
    }
}

/// Registrations that finish but are worthless (landmarks at one point or
/// on a line, left and right swapped, landmarks a kilometre off, the scan
/// a metre away) are rejected by the quality gates with the gate in the
/// reason, in the console and in `faces.parquet`; they had been published
/// as good faces, also with `--strict`.
#[test]
fn broken_registrations_are_rejected_by_the_quality_gates() {
    let dir = common::tempdir("gates");
    let scans = dir.join("scans");
    let o = SynthOptions {
        faces: 2,
        ..small()
    };
    synth::write_dataset(&scans, &o).unwrap();
    let base = synth::generate_face(0, &o).unwrap();
    let bad = |name: &str, edit: &dyn Fn(&mut synth::SynthFace)| {
        let mut f = base.clone();
        edit(&mut f);
        synth::write_face(&scans, name, &f).unwrap();
    };
    let nose = base.landmarks.get(LandmarkName::Pronasal).unwrap();
    bad("face_bad_coincident", &|f| {
        f.landmarks = f.landmarks.map(|_| nose)
    });
    bad("face_bad_collinear", &|f| {
        f.landmarks = f.landmarks.map(|p| [p[0], nose[1], nose[2] + 0.5 * p[0]])
    });
    bad("face_bad_swapped", &|f| {
        f.landmarks = Landmarks(
            f.landmarks
                .0
                .iter()
                .map(|(n, p)| (n.mirror(), *p))
                .collect(),
        )
    });
    bad("face_bad_far", &|f| {
        f.landmarks = f.landmarks.map(|p| [p[0] + 1e6, p[1], p[2]])
    });
    bad("face_bad_shifted", &|f| {
        for p in &mut f.scan.positions {
            p[1] += 1000.0;
        }
    });
    let expect = [
        ("face_bad_coincident", "min_landmark_scale"),
        ("face_bad_collinear", "min_landmark_flatness"),
        ("face_bad_swapped", "handedness"),
        ("face_bad_far", "max_landmark_off_scan_mm"),
        ("face_bad_shifted", "max_landmark_off_scan_mm"),
    ];
    let r = folder_recipe(&dir, "");
    let exe = env!("CARGO_BIN_EXE_build-corpus");
    let o = std::process::Command::new(exe)
        .args([r.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for (name, gate) in expect {
        let line = err
            .lines()
            .find(|l| l.contains(&format!("rejected {name}:")))
            .unwrap_or_else(|| panic!("{name} not rejected: {err}"));
        assert!(
            line.contains(&format!("rejected {name}: [gates] "))
                && line.contains("quality gates")
                && line.contains(gate),
            "{name}: expected {gate} in: {line}"
        );
    }
    assert!(!err.contains("0.000 mm"), "{err}");
    let out = dir.join("out");
    let failed = common::read_faces_str(&out, "gates_failed");
    let status = common::read_faces_str(&out, "status");
    for ((id, f), (_, st)) in failed.iter().zip(&status) {
        let broken = id.starts_with("face_bad");
        assert_eq!(st.as_deref() == Some("rejected"), broken, "{id}: {st:?}");
        assert_eq!(f.is_some(), broken, "{id}: gates_failed {f:?}");
    }
    for (id, code) in common::read_faces_str(&out, "reason_code") {
        let want = id.starts_with("face_bad").then_some("gates");
        assert_eq!(code.as_deref(), want, "{id}");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["faces_ok"], 2);
    // The good faces' metrics are recorded.
    let cov = read_faces_f64(&out, "gate_coverage");
    assert!(cov.iter().filter(|c| **c > 0.5).count() >= 2, "{cov:?}");
    // --strict makes a rejection fatal.
    let o = std::process::Command::new(exe)
        .args([r.to_str().unwrap(), "--quiet", "--strict"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    // With the gates off, the broken faces would be published (what the
    // build did before the gates): the gates are what rejects them.
    let off = folder_recipe(&dir, "\n[gates]\nenabled = false\n");
    let s = build(&off, None);
    assert_eq!(s.faces_ok, 7, "{:?}", s.rejected);
}

/// The shape model's files load in NumPy as schemas/tables.md documents
/// them: run by `.ci/run` with `FACECORPUS_PEER_PYTHON` naming a Python
/// that has numpy (it is not a dependency of the plain test command).
#[test]
#[ignore = "needs numpy: .ci/run makes a virtual environment and runs this with --ignored"]
fn the_shape_model_loads_in_numpy() {
    let py = std::env::var(facecorpus::release::baselines::PEER_PYTHON).unwrap_or_else(|_| {
        panic!(
            "set {} to a Python with numpy (.ci/run makes one)",
            facecorpus::release::baselines::PEER_PYTHON
        )
    });
    let dir = common::tempdir("model-numpy");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let r = folder_recipe(&dir, "\n[split]\ntest_fraction = 0.0\n");
    assert_eq!(build(&r, None).faces_ok, 4);
    let npz = dir.join("out/model/shape-model.npz");
    // The documented recipe: an instance is mean + b @ components; the
    // statismo layout is components.reshape(K, -1).T.
    let script = r#"
import json, sys
import numpy as np
m = np.load(sys.argv[1])
K, V = m["components"].shape[:2]
U = m["components"].reshape(K, -1).astype(np.float64)
b = np.sqrt(m["variances"]) * 0.5
x = m["mean"] + (b @ U).reshape(V, 3)
print(json.dumps({
    "files": sorted(m.files),
    "dtypes": {k: str(m[k].dtype) for k in m.files},
    "K": int(K), "V": int(V),
    "orthonormal": float(np.abs(U @ U.T - np.eye(K)).max()),
    "instance_first": [float(c) for c in x[0]],
    "pca_basis": list(U.T.shape),
    "triangles_max": int(m["triangles"].max()),
}))
"#;
    let out = std::process::Command::new(&py)
        .arg("-c")
        .arg(script)
        .arg(&npz)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        v["files"],
        serde_json::json!(["components", "mean", "triangles", "variances", "vertices"])
    );
    assert_eq!(v["dtypes"]["mean"], "float32");
    assert_eq!(v["dtypes"]["components"], "float32");
    assert_eq!(v["dtypes"]["variances"], "float64");
    assert_eq!(v["dtypes"]["vertices"], "uint32");
    assert_eq!(v["K"], 3);
    assert!(v["orthonormal"].as_f64().unwrap() < 1e-4, "{v}");
    // NumPy's instance is the Rust reader's.
    let a: BTreeMap<String, facecorpus::io::npy::NpyArray> = facecorpus::io::npz::read(&npz)
        .unwrap()
        .into_iter()
        .collect();
    let (k, nv) = (3usize, v["V"].as_u64().unwrap() as usize);
    assert!((v["triangles_max"].as_u64().unwrap() as usize) < nv);
    for c in 0..3 {
        let mut x = a["mean"].data[c];
        for i in 0..k {
            x += 0.5 * a["variances"].data[i].sqrt() * a["components"].data[i * 3 * nv + c];
        }
        let py_x = v["instance_first"][c].as_f64().unwrap();
        assert!((x - py_x).abs() < 1e-3, "{c}: {x} against {py_x}");
    }
}

// ---------------------------------------------------------------------------
// A build split over machines (issue 19, docs/scaling.md): shards into a
// shared cache, then the merge.

/// Runs the binary with `args`; (success, stderr).
fn run_cli(args: &[&str]) -> (bool, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A synth-mode recipe of six small faces in `dir` (`extra` appended).
fn shard_recipe(dir: &Path, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        format!(
            "[corpus]\nname = \"sharded\"\noutput = \"out\"\n\n[input]\nmode = \"synth\"\nglob = \"face_*.txt\"\ntruth = \"{{stem}}.truth.off\"\n\n[input.synth]\nfaces = 6\nscan_vertices = 6000\nreference_vertices = 2500\nseed = 5\n\n[landmarks]\nsource = \"file\"\n{extra}"
        ),
    )
    .unwrap();
    r
}

#[test]
fn shards_run_at_once_then_the_merge_computes_nothing_and_publishes_the_single_machine_bytes() {
    let dir = common::tempdir("shards");
    // The same recipe bytes in two folders: one built on one machine, one
    // in three shards that share a cache outside its output.
    let single = shard_recipe(&dir.join("single"), "");
    let sharded = shard_recipe(&dir.join("sharded"), "");
    let (ok, err) = run_cli(&[single.to_str().unwrap()]);
    assert!(ok, "{err}");
    let cache = dir.join("shared-cache");
    let c = cache.to_str().unwrap();
    let r = sharded.to_str().unwrap();

    // A shard never generates the input (its siblings would each do it).
    let (ok, err) = run_cli(&[r, "--shard", "0/3", "--cache", c]);
    assert!(!ok && err.contains("--if-missing"), "{err}");
    let (ok, err) = run_cli(&["train", r, "--if-missing", "--cache", c]);
    assert!(ok && err.contains("nothing to train"), "{err}");

    // The three shards at once, as an array job runs them.
    let kids: Vec<_> = (0..3)
        .map(|i| {
            std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
                .args([
                    r,
                    "--shard",
                    &format!("{i}/3"),
                    "--cache",
                    c,
                    "--threads",
                    "1",
                ])
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut computed = 0;
    for k in kids {
        let o = k.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains("no corpus was written"), "{err}");
        let line = err.lines().find(|l| l.starts_with("faces: ")).unwrap();
        computed += line["faces: ".len()..]
            .split(' ')
            .next()
            .unwrap()
            .parse::<usize>()
            .unwrap();
    }
    // Every face in exactly one shard, no corpus yet.
    assert_eq!(computed, 6);
    assert!(!dir.join("sharded/out/manifest.json").exists());
    assert!(cache.join(facecorpus::corpus::own::CACHE_MARKER).is_file());

    let (ok, err) = run_cli(&[r, "--merge", "3", "--cache", c]);
    assert!(ok, "{err}");
    assert!(err.contains("faces: 0 computed, 6 reused"), "{err}");
    assert!(!err.contains("merge: shard"), "{err}");
    assert_eq!(
        corpus_bytes(&dir.join("sharded/out")),
        corpus_bytes(&dir.join("single/out"))
    );
    // The shards' cache is outside the output: none was made there.
    assert!(!dir.join("sharded/out/.cache").exists());
}

#[test]
fn the_merge_names_the_faces_of_a_shard_that_did_not_run() {
    let dir = common::tempdir("shards-missing");
    let r = shard_recipe(&dir, "");
    let r = r.to_str().unwrap();
    let (ok, err) = run_cli(&["train", r, "--if-missing"]);
    assert!(ok, "{err}");
    for i in [0, 1] {
        let (ok, err) = run_cli(&[r, "--shard", &format!("{i}/3"), "--quiet"]);
        assert!(ok, "{err}");
    }
    let plan = Plan::load(Path::new(r)).unwrap();
    let mut left: Vec<String> = pipeline::discover(&plan)
        .unwrap()
        .into_iter()
        .map(|f| f.id)
        .filter(|id| pipeline::shard_of(id, 3) == 2)
        .collect();
    left.sort();
    // Six faces give shard 2 of 3 some (the assignment is fixed by the ids).
    assert!(!left.is_empty());
    let (ok, err) = run_cli(&[r, "--merge", "3"]);
    assert!(ok, "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("merge: shard 2 left"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(
        line.contains(&format!("left {} face(s)", left.len())),
        "{line}"
    );
    for id in &left {
        assert!(line.contains(id.as_str()), "{line}");
    }
    assert!(
        err.contains(&format!("faces: {} computed", left.len())),
        "{err}"
    );
    assert!(
        !err.contains("merge: shard 0") && !err.contains("merge: shard 1"),
        "{err}"
    );
}

#[test]
fn shards_are_stable_when_scans_are_added_and_refuse_bad_counts() {
    let ids: Vec<String> = (0..200).map(|k| format!("face_{k:03}")).collect();
    let before: Vec<u32> = ids.iter().map(|id| pipeline::shard_of(id, 7)).collect();
    // The assignment depends on the id alone: adding faces moves none.
    let mut more = ids.clone();
    more.extend((0..50).map(|k| format!("new_{k}")));
    let after: Vec<u32> = more.iter().map(|id| pipeline::shard_of(id, 7)).collect();
    assert_eq!(&after[..200], &before[..]);
    // Every shard gets faces (200 faces over 7: 28.6 each on average).
    for s in 0..7 {
        let n = before.iter().filter(|&&x| x == s).count();
        assert!((10..=50).contains(&n), "shard {s}: {n}");
    }
    for bad in ["3/3", "0/0", "1", "-1/2", "a/b", "0/10001"] {
        assert!(bad.parse::<pipeline::Shard>().is_err(), "{bad}");
    }
    assert_eq!(
        "2/5".parse::<pipeline::Shard>().unwrap(),
        pipeline::Shard { index: 2, count: 5 }
    );
}

#[test]
fn gc_removes_only_the_entries_no_face_uses() {
    let dir = common::tempdir("gc");
    let r = shard_recipe(&dir, "");
    let rs = r.to_str().unwrap();
    let (ok, err) = run_cli(&[rs, "--quiet"]);
    assert!(ok, "{err}");
    // Another smoothing: new smooth, face-check and register entries; the
    // old ones are used by no face now.
    std::fs::write(
        &r,
        std::fs::read_to_string(&r).unwrap() + "\n[smooth]\niterations = 5\n",
    )
    .unwrap();
    let (ok, err) = run_cli(&[rs, "--quiet"]);
    assert!(ok, "{err}");
    let cache = dir.join("out/.cache");
    let foreign = cache.join("smooth/notes.txt");
    std::fs::write(&foreign, "mine").unwrap();
    let count = |stage: &str| std::fs::read_dir(cache.join(stage)).unwrap().count();
    assert_eq!(count("smooth"), 13);

    let gc = |extra: &[&str]| {
        let mut args = vec!["gc", rs];
        args.extend(extra);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
            .args(&args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let dry = gc(&["--dry-run"]);
    assert!(dry.contains("would remove 24 "), "{dry}");
    assert_eq!(count("smooth"), 13);
    let done = gc(&[]);
    assert!(
        done.contains("removed 24 ") && done.contains("of 6 faces"),
        "{done}"
    );
    assert!(done.contains("left alone: 1 "), "{done}");
    // despike (shared) stays; smooth, face_check, register and summary
    // lose their old six each; the user's file stays.
    assert_eq!(count("smooth"), 7);
    assert_eq!(count("despike"), 6);
    assert!(foreign.is_file());
    let (ok, err) = run_cli(&[rs]);
    assert!(ok && err.contains("faces: 0 computed, 6 reused"), "{err}");

    // A cache folder a build did not make is refused, by the build and by gc.
    let theirs = dir.join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("thesis.pdf"), "x").unwrap();
    let t = theirs.to_str().unwrap();
    let (ok, err) = run_cli(&[rs, "--cache", t]);
    assert!(!ok && err.contains("not a facecorpus cache"), "{err}");
    let (ok, err) = run_cli(&["gc", rs, "--cache", t]);
    assert!(!ok && err.contains("marker"), "{err}");
    assert!(theirs.join("thesis.pdf").is_file());
    // Nor can the cache be the output folder, or hold it.
    for c in [dir.join("out"), dir.to_path_buf()] {
        let (ok, err) = run_cli(&[rs, "--cache", c.to_str().unwrap()]);
        assert!(!ok && err.contains("holds the output folder"), "{err}");
    }
}

#[test]
fn slurm_dry_run_prints_three_chained_scripts_and_writes_nothing() {
    let dir = common::tempdir("slurm-dry");
    let r = shard_recipe(&dir, "");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args([
            "slurm",
            r.to_str().unwrap(),
            "--shards",
            "4",
            "--partition",
            "short",
        ])
        .args(["--time", "2:00:00", "--cpus", "2", "--dry-run"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    for want in [
        "train.sbatch",
        "train '",
        "--if-missing",
        "#SBATCH --array=0-3",
        "--shard \"${SLURM_ARRAY_TASK_ID}/4\"",
        "shard-%a.out",
        "--merge 4",
        "#SBATCH --partition=short",
        "#SBATCH --time=2:00:00",
        "#SBATCH --cpus-per-task=2",
        "--threads \"${SLURM_CPUS_PER_TASK:-1}\"",
        "#SBATCH --kill-on-invalid-dep=yes",
    ] {
        assert!(text.contains(want), "no `{want}` in\n{text}");
    }
    assert!(!dir.join("out").exists(), "a dry run wrote into the output");
    let (ok, err) = run_cli(&[
        "slurm",
        r.to_str().unwrap(),
        "--shards",
        "2",
        "--time",
        "2h",
    ]);
    assert!(!ok && err.contains("--time"), "{err}");
    // A name cannot smuggle in a directive; a path with a space cannot be
    // put on an #SBATCH line, and is refused.
    let text = std::fs::read_to_string(&r).unwrap();
    let sneaky = dir.join("sneaky.toml");
    std::fs::write(
        &sneaky,
        text.replace("name = \"sharded\"", "name = \"x\\n#SBATCH --mem=1\""),
    )
    .unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args([
            "slurm",
            sneaky.to_str().unwrap(),
            "--shards",
            "2",
            "--dry-run",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(printed.contains("x #SBATCH --mem=1"), "{printed}");
    assert!(
        !printed.lines().any(|l| l.starts_with("#SBATCH --mem")),
        "{printed}"
    );
    let spaced = dir.join("spaced.toml");
    std::fs::write(
        &spaced,
        text.replace("output = \"out\"", "output = \"out dir\""),
    )
    .unwrap();
    let (ok, err) = run_cli(&[
        "slurm",
        spaced.to_str().unwrap(),
        "--shards",
        "2",
        "--dry-run",
    ]);
    assert!(!ok && err.contains("spaces"), "{err}");
}

#[test]
fn slurm_submits_train_then_the_shards_after_it_then_the_merge_after_them() {
    let dir = common::tempdir("slurm-fake");
    let r = shard_recipe(&dir, "");
    // A stand-in for sbatch: logs its arguments, prints job ids 101, 102, ...
    let log = dir.join("sbatch.log");
    let fake = dir.join("sbatch");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\necho \"$@\" >> '{}'\nn=$(wc -l < '{}')\necho $((100 + n))\n",
            log.display(),
            log.display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(["slurm", r.to_str().unwrap(), "--shards", "3"])
        .env("FACECORPUS_SBATCH", &fake)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let calls = std::fs::read_to_string(&log).unwrap();
    let calls: Vec<&str> = calls.lines().collect();
    assert_eq!(calls.len(), 3, "{calls:?}");
    assert!(calls[0].starts_with("--parsable ") && calls[0].ends_with("train.sbatch"));
    assert!(calls[1].contains("--dependency=afterok:101") && calls[1].ends_with("shards.sbatch"));
    assert!(calls[2].contains("--dependency=afterok:102") && calls[2].ends_with("merge.sbatch"));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("merge  103"), "{stdout}");
    let scripts = dir.join("out/.slurm");
    let shards = std::fs::read_to_string(scripts.join("shards.sbatch")).unwrap();
    assert!(
        shards.contains("--shard \"${SLURM_ARRAY_TASK_ID}/3\""),
        "{shards}"
    );
    assert!(scripts.join("logs").is_dir());
}

/// The demo recipe through a real Slurm: `build-corpus slurm` submits the
/// training job, three shards and the merge; the merged corpus has the
/// bytes of a build on one machine and the merge computed nothing. Run by
/// `.ci/run` after `scripts/slurm-local.sh start` (a one-node cluster),
/// with SLURM_CONF set.
#[test]
#[ignore = "needs a Slurm cluster: .ci/run starts one (scripts/slurm-local.sh) and runs this with --ignored"]
fn the_demo_recipe_through_slurm_in_three_shards_has_the_single_machine_bytes() {
    let squeue = |args: &[&str]| {
        std::process::Command::new("squeue")
            .args(args)
            .output()
            .unwrap_or_else(|e| {
                panic!("squeue cannot run ({e}): start a cluster with scripts/slurm-local.sh")
            })
    };
    let o = squeue(&["--noheader"]);
    assert!(
        o.status.success(),
        "squeue fails ({}): start a cluster with scripts/slurm-local.sh and set SLURM_CONF",
        String::from_utf8_lossy(&o.stderr)
    );
    let dir = common::tempdir("slurm-demo");
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/demo.toml");
    let recipe = |side: &str| {
        let r = dir.join(side).join("recipes/demo.toml");
        std::fs::create_dir_all(r.parent().unwrap()).unwrap();
        std::fs::copy(&demo, &r).unwrap();
        r
    };
    let (single, sharded) = (recipe("single"), recipe("sharded"));
    let (ok, err) = run_cli(&[single.to_str().unwrap(), "--quiet"]);
    assert!(ok, "{err}");

    let cache = dir.join("shared-cache");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(["slurm", sharded.to_str().unwrap(), "--shards", "3"])
        .args(["--cache", cache.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let id = |what: &str| -> String {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(what))
            .and_then(|l| l.split_whitespace().next())
            .unwrap_or_else(|| panic!("no {what} job in {stdout}"))
            .to_string()
    };
    let (train, shards, merge) = (id("train "), id("shards "), id("merge "));
    let jobs = format!("{train},{shards},{merge}");
    let logs = dir.join("sharded/demo-corpus/.slurm/logs");
    let t = std::time::Instant::now();
    loop {
        let o = squeue(&["--noheader", "--jobs", &jobs]);
        let q = String::from_utf8_lossy(&o.stdout).into_owned();
        // squeue refuses ids that have left the queue on some versions.
        if q.trim().is_empty() || !o.status.success() {
            break;
        }
        assert!(
            !q.contains("DependencyNeverSatisfied"),
            "a job failed: {q}\n{}",
            read_logs(&logs)
        );
        assert!(
            t.elapsed().as_secs() < 1500,
            "the jobs did not finish in 25 minutes: {q}\n{}",
            read_logs(&logs)
        );
        std::thread::sleep(std::time::Duration::from_secs(2));
    }
    let merged = std::fs::read_to_string(logs.join(format!("merge-{merge}.out")))
        .unwrap_or_else(|e| panic!("no merge log ({e}):\n{}", read_logs(&logs)));
    assert!(
        merged.contains("faces: 0 computed, 24 reused"),
        "{merged}\n{}",
        read_logs(&logs)
    );
    for i in 0..3 {
        let s = std::fs::read_to_string(logs.join(format!("shard-{i}.out"))).unwrap();
        assert!(s.contains("no corpus was written"), "{s}");
    }
    assert_eq!(
        corpus_bytes(&dir.join("sharded/demo-corpus")),
        corpus_bytes(&dir.join("single/demo-corpus"))
    );
}

/// Every log in `dir`, for a failure's message.
fn read_logs(dir: &Path) -> String {
    let mut out = String::new();
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map(|rd| rd.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    files.sort();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(30).collect();
        out.push_str(&format!("==> {} <==\n", f.display()));
        for l in tail.iter().rev() {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}
