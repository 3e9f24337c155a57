//! Registration on real faces with known dense correspondence.
//!
//! Faces that share a topology with the reference (the MeshMonk SIMPOP
//! faces share the template's; Surrey Face Model samples share the SFM
//! mean's) are re-scanned with the virtual scanner, which gives them a new
//! topology and sampling. Registering the reference onto the re-scan and
//! comparing vertex i with the face's own vertex i measures the
//! correspondence error in mm, over the vertices the scan covers. The
//! bounds were measured (docs/registration.md) with margin. The shape
//! model is checked here too, on faces drawn from the Surrey model.

use crate::common;

use facecorpus::frame::FrameTransform;
use facecorpus::geometry::spatial::SurfaceIndex;
use facecorpus::landmarks::Landmarks;
use facecorpus::measure;
use facecorpus::mesh::Mesh;
use facecorpus::register::{register, Reference, RegisterParams};
use facecorpus::stats::Stats;
use facecorpus::synth::scanner::{scan, ScanOptions};
use facecorpus::synth::sfm::SurreyModel;
use facecorpus::{io, pipeline};
use rand::SeedableRng;

/// +y up, +z front (MeshMonk, SFM, menpo) to the canonical frame.
fn yup() -> FrameTransform {
    FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap()
}

fn load(path: &std::path::Path) -> Mesh {
    let mut m = io::read_mesh(path, None, &io::ReadOptions::default()).unwrap();
    let f = yup();
    for p in &mut m.positions {
        *p = f.apply(*p);
    }
    m
}

struct Case {
    tps: Stats,
    result: Stats,
}

/// Re-scans `face` (same topology as `reference`), registers and measures.
fn run(
    reference: &Reference,
    face: &Mesh,
    face_lm: &Landmarks,
    vertices: usize,
    p: &RegisterParams,
) -> Case {
    let s = scan(
        face,
        &ScanOptions {
            target_vertices: vertices,
            seed: 7,
            ..Default::default()
        },
    )
    .unwrap();
    let mut m = s.mesh;
    facecorpus::geometry::smooth::taubin(&mut m, &Default::default());
    let idx = SurfaceIndex::new(&m).unwrap();
    let r = register(reference, &idx, face_lm, p).unwrap();
    let covered = measure::covered(&face.positions, &idx, 2.0);
    let err = |x: &[[f64; 3]]| {
        Stats::of(&measure::correspondence_errors(
            x,
            &face.positions,
            &covered,
        ))
    };
    Case {
        tps: err(&r.snapshots[0]),
        result: err(r.positions()),
    }
}

fn mean_of(cases: &[Case], f: impl Fn(&Case) -> f64) -> f64 {
    cases.iter().map(f).sum::<f64>() / cases.len() as f64
}

#[test]
fn template_onto_rescanned_simpop_faces() {
    let d = common::samples().join("meshmonk");
    let template = load(&d.join("Template.obj"));
    let lm = pipeline::read_landmarks(&d.join("Template.landmarks.json"), &yup()).unwrap();
    assert_eq!(lm.len(), 5);
    let mut by_preset = Vec::new();
    for (name, p) in [
        ("thesis", RegisterParams::thesis()),
        ("default", RegisterParams::default()),
    ] {
        let reference = Reference::new(template.clone(), lm.clone(), p.refit.samples).unwrap();
        let cases: Vec<Case> = [1, 9, 17, 33]
            .iter()
            .map(|k| {
                let face = load(&d.join(format!("simulated/SIMPOP_{k:02}.obj")));
                assert_eq!(face.n_vertices(), template.n_vertices());
                let face_lm = facecorpus::landmarks::transfer(&lm, &template, &face).unwrap();
                run(&reference, &face, &face_lm, 30_000, &p)
            })
            .collect();
        let tps = mean_of(&cases, |c| c.tps.mean);
        let mean = mean_of(&cases, |c| c.result.mean);
        let p95 = mean_of(&cases, |c| c.result.p95);
        println!("SIMPOP {name}: after TPS {tps:.2} mm; final mean {mean:.2} mm, p95 {p95:.2} mm");
        by_preset.push((mean, p95));
    }
    let (thesis, default) = (by_preset[0], by_preset[1]);
    assert!(
        thesis.0 < BOUND_SIMPOP_THESIS,
        "thesis preset mean {:.2} mm",
        thesis.0
    );
    assert!(
        default.0 < BOUND_SIMPOP_DEFAULT,
        "default preset mean {:.2} mm",
        default.0
    );
    assert!(
        default.1 < BOUND_SIMPOP_DEFAULT_P95,
        "default preset p95 {:.2} mm",
        default.1
    );
    assert!(
        default.0 < thesis.0,
        "the default preset should beat the thesis preset"
    );
}

// Bounds: the measured values (printed by the tests; the computation is
// deterministic) plus about 15 %, so that deliberate small changes pass and
// a real regression fails. Measured: SIMPOP thesis 2.34 mm, default 1.74 mm
// (p95 4.51 mm); SFM default 2.00 mm; DemoFace final median distance
// 0.03 mm, p95 0.18 mm. The DESIGN notes report the MeshMonk peer at 1.8
// (SIMPOP) and 3.6 mm (SFM) on the same kind of case.
const BOUND_SIMPOP_THESIS: f64 = 2.7;
const BOUND_SIMPOP_DEFAULT: f64 = 2.0;
const BOUND_SIMPOP_DEFAULT_P95: f64 = 5.2;
const BOUND_SFM_DEFAULT: f64 = 2.3;
const BOUND_DEMOFACE_MEDIAN: f64 = 0.1;
const BOUND_DEMOFACE_P95: f64 = 0.5;
const BOUND_PRIOR_TRUTH: f64 = 1.5;

#[test]
fn sfm_mean_onto_rescanned_random_faces() {
    let model = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let mean = model.mean_face();
    let p = RegisterParams::default();
    let reference = Reference::new(mean.clone(), model.landmarks(&mean), p.refit.samples).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let cases: Vec<Case> = (0..4)
        .map(|_| {
            let face = model.random_face(&mut rng);
            run(&reference, &face, &model.landmarks(&face), 30_000, &p)
        })
        .collect();
    let m = mean_of(&cases, |c| c.result.mean);
    println!(
        "SFM default: after TPS {:.2} mm; final mean {m:.2} mm, p95 {:.2} mm ({} landmarks)",
        mean_of(&cases, |c| c.tps.mean),
        mean_of(&cases, |c| c.result.p95),
        reference.landmarks.len()
    );
    assert!(m < BOUND_SFM_DEFAULT, "SFM mean error {m:.2} mm");
}

/// A Surrey model prior guides registrations with five landmarks
/// (docs/registration.md#model-guided-registration). Two models of 60
/// other Surrey faces (seed 101) over the face regions: one of their true
/// shapes (no registration error: the method's reach), one of their
/// registrations with all 12 landmarks (what a corpus learns). Four test
/// faces (seed 11), re-scanned, registered with five landmarks. (With 20
/// faces neither model helps: docs/registration.md.) Measured: no model
/// 2.77 mm, the registered faces' model 2.11 mm, the true shapes' 1.06 mm.
#[test]
fn a_shape_model_guides_registrations_with_five_landmarks() {
    use facecorpus::landmarks::LandmarkName as L;
    use facecorpus::register::prior::ModelPrior;
    use facecorpus::shape_model::{self, file::ModelFile};
    let sfm = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let mean = sfm.mean_face();
    let mean_lm = sfm.landmarks(&mean);
    let p = RegisterParams::default();
    let base = || Reference::new(mean.clone(), mean_lm.clone(), p.refit.samples).unwrap();
    use facecorpus::corpus::shape::{model_triangles, model_vertices};
    let labels = facecorpus::corpus::regions::label(&mean.positions, &mean_lm).unwrap();
    let vertices = model_vertices(&Default::default(), Some(&labels), mean.n_vertices());
    let triangles = model_triangles(&mean, &vertices);
    let at =
        |x: &[[f64; 3]]| -> Vec<[f64; 3]> { vertices.iter().map(|&v| x[v as usize]).collect() };
    let prior_of = |shapes: &[Vec<[f64; 3]>]| {
        let model = shape_model::fit(
            shapes,
            &at(&mean.positions),
            facecorpus::score::Alignment::Rigid,
            200,
        )
        .unwrap()
        .model;
        let file = ModelFile {
            path: "test".into(),
            model,
            vertices: vertices.clone(),
            triangles: triangles.clone(),
        };
        base().with_prior(ModelPrior::new(file, &mean, &mean_lm, 0).unwrap())
    };
    let rescan = |face: &Mesh| {
        let s = scan(
            face,
            &ScanOptions {
                target_vertices: 30_000,
                seed: 7,
                ..Default::default()
            },
        )
        .unwrap();
        let mut m = s.mesh;
        facecorpus::geometry::smooth::taubin(&mut m, &Default::default());
        m
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(101);
    let train: Vec<Mesh> = (0..60).map(|_| sfm.random_face(&mut rng)).collect();
    let truth_prior = prior_of(&train.iter().map(|f| at(&f.positions)).collect::<Vec<_>>());
    let plain = base();
    let registered: Vec<Vec<[f64; 3]>> = train
        .iter()
        .map(|f| {
            let idx = SurfaceIndex::new(&rescan(f)).unwrap();
            at(register(&plain, &idx, &sfm.landmarks(f), &p)
                .unwrap()
                .positions())
        })
        .collect();
    let corpus_prior = prior_of(&registered);
    let five = [
        L::EndocanthionRight,
        L::EndocanthionLeft,
        L::Pronasal,
        L::CheilionRight,
        L::CheilionLeft,
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut e_plain, mut e_corpus, mut e_truth) = (0.0, 0.0, 0.0);
    for _ in 0..4 {
        let face = sfm.random_face(&mut rng);
        let mut lm = sfm.landmarks(&face);
        lm.0.retain(|n, _| five.contains(n));
        let m = rescan(&face);
        let idx = SurfaceIndex::new(&m).unwrap();
        let covered = measure::covered(&face.positions, &idx, 2.0);
        let err = |r: &Reference| {
            let x = register(r, &idx, &lm, &p).unwrap();
            Stats::of(&measure::correspondence_errors(
                x.positions(),
                &face.positions,
                &covered,
            ))
            .mean
                / 4.0
        };
        e_plain += err(&plain);
        e_corpus += err(&corpus_prior);
        e_truth += err(&truth_prior);
    }
    println!(
        "five landmarks: no model {e_plain:.2} mm, a model of 60 registered faces {e_corpus:.2} mm, of their true shapes {e_truth:.2} mm"
    );
    assert!(e_truth < BOUND_PRIOR_TRUTH, "{e_truth:.2} mm");
    assert!(
        e_truth < 0.6 * e_plain,
        "{e_truth:.2} against {e_plain:.2} mm"
    );
    assert!(
        e_corpus < 0.9 * e_plain,
        "{e_corpus:.2} against {e_plain:.2} mm"
    );
}

#[test]
fn template_onto_the_real_demo_face() {
    let d = common::samples().join("meshmonk");
    let template = load(&d.join("Template.obj"));
    let lm = pipeline::read_landmarks(&d.join("Template.landmarks.json"), &yup()).unwrap();
    let mut demo = load(&d.join("DemoFace_10K.obj"));
    facecorpus::geometry::smooth::taubin(&mut demo, &Default::default());
    let demo_lm = pipeline::read_landmarks(&d.join("DemoFace.landmarks.json"), &yup()).unwrap();
    let p = RegisterParams::default();
    let reference = Reference::new(template, lm, p.refit.samples).unwrap();
    let idx = SurfaceIndex::new(&demo).unwrap();
    let r = register(&reference, &idx, &demo_lm, &p).unwrap();
    let d0 = Stats::of(&measure::surface_distances(&r.snapshots[0], &idx));
    let d1 = Stats::of(&measure::surface_distances(r.positions(), &idx));
    println!(
        "DemoFace: surface distance after TPS median {:.2} mm, final median {:.2} mm, p95 {:.2} mm",
        d0.median, d1.median, d1.p95
    );
    assert!(d1.median < BOUND_DEMOFACE_MEDIAN, "median {:.2}", d1.median);
    assert!(d1.p95 < BOUND_DEMOFACE_P95, "p95 {:.2}", d1.p95);
    assert!(d1.median < d0.median);
}

/// The face regions (`corpus::regions`) of the two real references: every
/// face region has a real share of the vertices, and the regions stack as
/// a face does (forehead over eyes over nose over mouth over chin, the eyes
/// either side of the nose, the cheeks beside it).
#[test]
fn the_real_references_get_face_regions_in_their_anatomical_order() {
    use facecorpus::corpus::regions::{self, REGIONS};
    let template = common::real_in_canonical_frame("meshmonk/Template.obj");
    let f = FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap();
    let template_lm = pipeline::read_landmarks(
        &common::samples().join("meshmonk/Template.landmarks.json"),
        &f,
    )
    .unwrap();
    let model = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let mean = model.mean_face();
    let mean_lm = model.landmarks(&mean);
    for (name, mesh, lm) in [
        ("MeshMonk template", &template, &template_lm),
        ("Surrey mean", &mean, &mean_lm),
    ] {
        let labels = regions::label(&mesh.positions, lm).unwrap();
        let n = labels.len() as f64;
        let counts = regions::counts(&labels);
        let centre = |r: usize| {
            let pts: Vec<[f64; 3]> = mesh
                .positions
                .iter()
                .zip(&labels)
                .filter(|(_, l)| **l as usize == r)
                .map(|(p, _)| *p)
                .collect();
            let k = pts.len() as f64;
            pts.iter().fold([0.0; 3], |a, p| {
                [a[0] + p[0] / k, a[1] + p[1] / k, a[2] + p[2] / k]
            })
        };
        for (r, c) in counts.iter().enumerate().take(6) {
            assert!(
                *c as f64 > 0.02 * n,
                "{name}: {} has {c} of {n} vertices ({counts:?})",
                REGIONS[r]
            );
        }
        let z = |r: &str| centre(regions::index(r).unwrap())[2];
        let order = ["forehead", "eyes", "nose", "mouth", "chin"];
        for w in order.windows(2) {
            assert!(
                z(w[0]) > z(w[1]),
                "{name}: {} at z {:.1}, {} at {:.1}",
                w[0],
                z(w[0]),
                w[1],
                z(w[1])
            );
        }
        // Each eye region's side holds about half of it; the nose is central.
        let eyes = regions::index("eyes").unwrap() as u8;
        let right = mesh
            .positions
            .iter()
            .zip(&labels)
            .filter(|(p, l)| {
                **l == eyes && p[0] > lm.get(facecorpus::LandmarkName::Pronasal).unwrap()[0]
            })
            .count() as f64;
        let share = right / counts[eyes as usize] as f64;
        assert!(
            (share - 0.5).abs() < 0.1,
            "{name}: {share:.2} of the eye region on the right"
        );
        let nose_x = centre(regions::index("nose").unwrap())[0];
        let prn_x = lm.get(facecorpus::LandmarkName::Pronasal).unwrap()[0];
        assert!(
            (nose_x - prn_x).abs() < 3.0,
            "{name}: nose centre x {nose_x:.1}, nose tip {prn_x:.1}"
        );
    }
}

/// The shape model (`facecorpus::shape_model`) of faces drawn from the
/// Surrey Face Model, a real PCA model of real faces: 16 faces, a full
/// two-level design (every sign combination of ±1 standard deviation) on
/// its first four components, each face turned and moved. The rigid
/// Procrustes alignment takes out of each Surrey direction what it shares
/// with rotations and translations of the mean (its first direction has
/// about 12 % of its energy there); what is left, `d_j`, is what the model
/// must find: four components spanning the `d_j` (each captured to 99.99 %)
/// with total variance `16/15 sum |d_j|^2` (the sample variance of ±1 over
/// 16 faces) to within 0.1 % (measured: 0.012 %). A new face of the first four Surrey
/// components, turned, is rebuilt by four components.
#[test]
fn the_shape_model_of_surrey_faces_finds_the_surrey_components() {
    use facecorpus::geometry::tps::Alignment;
    use facecorpus::mesh::{add, cross, scale, sub};
    use facecorpus::shape_model::{dot, fit};
    let sfm = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let mean = sfm.mean_face().positions;
    let turned = |m: &Mesh, i: usize| -> Vec<[f64; 3]> {
        let a = (i as f64 * 2.3 - 18.0).to_radians();
        let (s, c) = a.sin_cos();
        m.positions
            .iter()
            .map(|p| {
                [
                    c * p[0] + s * p[1] + i as f64,
                    -s * p[0] + c * p[1],
                    p[2] - 2.0 * i as f64,
                ]
            })
            .collect()
    };
    let faces: Vec<Vec<[f64; 3]>> = (0..16)
        .map(|i| {
            let c: Vec<f64> = (0..4)
                .map(|j| if i >> j & 1 == 1 { 1.0 } else { -1.0 })
                .collect();
            turned(&sfm.face(&c, &[]), i)
        })
        .collect();
    let f = fit(&faces, &mean, Alignment::Rigid, 50).unwrap();
    let m = &f.model;
    assert!(m.explained(4) > 0.999, "{}", m.explained(4));
    // The rigid motions of the mean, orthonormalised: three translations
    // and three small rotations about its centroid.
    let n = mean.len() as f64;
    let c = scale(mean.iter().fold([0.0; 3], |a, p| add(a, *p)), 1.0 / n);
    let mut rigid: Vec<Vec<[f64; 3]>> = Vec::new();
    for a in 0..3 {
        let mut e = [0.0; 3];
        e[a] = 1.0;
        rigid.push(mean.iter().map(|_| e).collect());
        rigid.push(mean.iter().map(|p| cross(e, sub(*p, c))).collect());
    }
    let mut basis: Vec<Vec<[f64; 3]>> = Vec::new();
    for mut v in rigid {
        for b in &basis {
            let k = dot(&v, b);
            v.iter_mut()
                .zip(b)
                .for_each(|(x, y)| *x = sub(*x, scale(*y, k)));
        }
        let l = dot(&v, &v).sqrt();
        basis.push(v.iter().map(|x| scale(*x, 1.0 / l)).collect());
    }
    let mut want = 0.0;
    for j in 0..4 {
        let mut cj = vec![0.0; 4];
        cj[j] = 1.0;
        let mut d: Vec<[f64; 3]> = sfm
            .face(&cj, &[])
            .positions
            .iter()
            .zip(&mean)
            .map(|(p, q)| sub(*p, *q))
            .collect();
        let whole = dot(&d, &d);
        for b in &basis {
            let k = dot(&d, b);
            d.iter_mut()
                .zip(b)
                .for_each(|(x, y)| *x = sub(*x, scale(*y, k)));
        }
        let left = dot(&d, &d);
        want += 16.0 / 15.0 * left;
        // The share of d_j in the model's first four components.
        let captured: f64 = m.components[..4]
            .iter()
            .map(|u| dot(&d, u).powi(2))
            .sum::<f64>()
            / left;
        println!(
            "Surrey direction {j}: {:.1} % of it rigid, {:.4} of the rest in the model's first four components",
            100.0 * (1.0 - left / whole),
            captured
        );
        assert!(captured > 0.9999, "direction {j}: {captured}");
    }
    let got: f64 = m.variances[..4].iter().sum();
    println!("variance of the four components {got:.1} mm², the design's {want:.1} mm²");
    assert!((got - want).abs() < 0.001 * want, "{got} against {want}");
    // A new face of the first four components, turned: rebuilt by four.
    let new = turned(&sfm.face(&[0.5, -1.5, 0.8, 0.3], &[]), 7);
    let e = m.errors(&m.align(&new).unwrap());
    println!(
        "new Surrey face: error {:.3} mm with the mean, {:.4} mm with 4 components",
        e[0], e[4]
    );
    assert!(e[0] > 1.0 && e[4] < 0.02 * e[0], "{e:?}");
}

/// Measures the shape model of a built corpus with dense truth (the
/// Surrey corpus of `recipes/sfm.toml` at `sfm-corpus/` in the checkout,
/// or `$FACECORPUS_MODEL_CORPUS`, such as `synth150-corpus`) against the
/// dense truth (`<corpus>/sfm/<id>.truth.off` or `<corpus>/synth/...`): the corpus's model (built from the registered train
/// faces) and a model of the train faces' true shapes (the same faces and
/// vertices, perfect correspondence), each describing the test faces'
/// true shapes. What separates the two is the registration's error.
/// Prints a table (docs/model.md); asserts only that it could measure.
#[test]
#[ignore = "needs a built corpus with truth: cargo run --release -- recipes/sfm.toml first"]
fn measure_model_against_truth() {
    use facecorpus::shape_model::{fit, ModelParams};
    let dir = std::env::var_os("FACECORPUS_MODEL_CORPUS").map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sfm-corpus"),
        std::path::PathBuf::from,
    );
    let (info, rows) = facecorpus::release::read::model(&dir)
        .unwrap()
        .expect("the corpus has a shape model");
    let arrays: std::collections::BTreeMap<String, facecorpus::io::npy::NpyArray> =
        io::npz::read(&dir.join("model/shape-model.npz"))
            .unwrap()
            .into_iter()
            .collect();
    let vertices: Vec<usize> = arrays["vertices"]
        .data
        .iter()
        .map(|&v| v as usize)
        .collect();
    let corpus = facecorpus::release::read::Corpus::read(&dir).unwrap();
    let at = |m: &Mesh| -> Vec<[f64; 3]> { vertices.iter().map(|&v| m.positions[v]).collect() };
    let read =
        |p: std::path::PathBuf| io::read_mesh(&p, None, &io::ReadOptions::default()).unwrap();
    let truth_dir = ["sfm", "synth"]
        .iter()
        .map(|d| dir.join(d))
        .find(|d| d.is_dir())
        .expect("the corpus's generated scans (sfm/ or synth/) with their truth");
    let (mut train_truth, mut test_truth) = (vec![], vec![]);
    for f in corpus.ok_faces() {
        let truth = at(&read(truth_dir.join(format!("{}.truth.off", f.face))));
        if f.split == "train" {
            train_truth.push(truth);
        } else {
            test_truth.push(truth);
        }
    }
    let reference = read(dir.join("reference.off"));
    let anchor = at(&reference);
    let p = ModelParams::default();
    let truth_model = fit(&train_truth, &anchor, p.alignment, p.max_components)
        .unwrap()
        .model;
    // The corpus's model, refitted from its published train meshes (the
    // same as model/shape-model.npz: tests/build.rs checks that).
    let train_reg: Vec<Vec<[f64; 3]>> = info
        .train_faces
        .iter()
        .map(|id| at(&read(dir.join(format!("meshes/{id}.off")))))
        .collect();
    let corpus_model = fit(&train_reg, &anchor, p.alignment, p.max_components)
        .unwrap()
        .model;
    let gen = |m: &facecorpus::shape_model::ShapeModel, faces: &[Vec<[f64; 3]>]| {
        let e = facecorpus::shape_model::quality::generalisation(m, faces).unwrap();
        let k = e.iter().map(Vec::len).min().unwrap();
        (0..k)
            .map(|j| e.iter().map(|f| f[j]).sum::<f64>() / e.len() as f64)
            .collect::<Vec<f64>>()
    };
    let truth_by_truth = gen(&truth_model, &test_truth);
    let truth_by_corpus = gen(&corpus_model, &test_truth);
    println!(
        "{}: {} train, {} test faces, {} vertices; components for 90/95/99 %: corpus {:?}/{:?}/{:?}, truth {:?}/{:?}/{:?}",
        dir.display(),
        train_truth.len(),
        test_truth.len(),
        vertices.len(),
        corpus_model.components_for(0.90),
        corpus_model.components_for(0.95),
        corpus_model.components_for(0.99),
        truth_model.components_for(0.90),
        truth_model.components_for(0.95),
        truth_model.components_for(0.99),
    );
    println!("| components | corpus model: registered test faces | corpus model: true test shapes | truth model: true test shapes |\n|---:|---:|---:|---:|");
    for k in [0usize, 1, 2, 5, 10, 20, 30, 50, 80, 100, 150] {
        let (Some(a), Some(b), Some(r)) = (
            truth_by_corpus.get(k),
            truth_by_truth.get(k),
            rows.iter().find(|r| r.components == k),
        ) else {
            continue;
        };
        println!(
            "| {k} | {:.2} | {a:.2} | {b:.2} |",
            r.generalisation_mean_mm.unwrap_or(f64::NAN)
        );
    }
    assert!(!test_truth.is_empty());
}
