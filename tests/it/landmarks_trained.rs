//! The trained eye-corner and nostril detector on synthetic faces: model
//! determinism and file round trip, localisation error on held-out faces,
//! colour handling and input errors. `measure_*` tests (ignored) print the
//! numbers of the report at full size:
//! `cargo test --release --test landmarks_trained -- --ignored --nocapture`.

use crate::common;

use facecorpus::geometry::features::{local_features, VertexFeatures};
use facecorpus::geometry::{smooth, spikes};
use facecorpus::landmarks::trained::{
    detect, detect_with, train, ClassifierChoice, DetectOptions, Pick, TrainParams, TrainReport,
    TrainedModel, TrainingFace, TRAINED,
};
use facecorpus::landmarks::{LandmarkName, Landmarks};
use facecorpus::mesh::{self, Mesh};
use facecorpus::synth::{self, SynthOptions};
use rayon::prelude::*;
use std::sync::OnceLock;
use std::time::Instant;

const TRAIN: usize = 20;
const TEST: usize = 5;

struct Face {
    id: String,
    mesh: Mesh,
    features: VertexFeatures,
    landmarks: Landmarks,
}

impl Face {
    fn training(&self) -> TrainingFace<'_> {
        TrainingFace {
            id: &self.id,
            mesh: &self.mesh,
            features: &self.features,
            landmarks: &self.landmarks,
            control: None,
        }
    }

    fn uncoloured(&self) -> Face {
        let mut mesh = self.mesh.clone();
        mesh.colors = None;
        let features = local_features(&mesh, &Default::default()).unwrap();
        Face {
            id: self.id.clone(),
            mesh,
            features,
            landmarks: self.landmarks.clone(),
        }
    }
}

/// Spike removal, smoothing and local features, as the pipeline does.
fn prepare(id: String, mut mesh: Mesh, landmarks: Landmarks) -> Face {
    spikes::despike(&mut mesh, &Default::default());
    smooth::taubin(&mut mesh, &Default::default());
    let features = local_features(&mesh, &Default::default()).unwrap();
    Face {
        id,
        mesh,
        features,
        landmarks,
    }
}

fn synth_opts(scan_vertices: usize) -> SynthOptions {
    SynthOptions {
        faces: TRAIN + TEST,
        scan_vertices,
        reference_vertices: 8_000,
        ..SynthOptions::default()
    }
}

fn make_faces(opts: &SynthOptions, range: std::ops::Range<usize>) -> Vec<Face> {
    range
        .into_par_iter()
        .map(|k| {
            let f = synth::generate_face(k, opts).unwrap();
            prepare(synth::face_name(k), f.scan, f.landmarks)
        })
        .collect()
}

struct Data {
    reference: Mesh,
    reference_landmarks: Landmarks,
    faces: Vec<Face>,
}

fn data() -> &'static Data {
    static D: OnceLock<Data> = OnceLock::new();
    D.get_or_init(|| {
        let opts = synth_opts(15_000);
        let (reference, reference_landmarks) = synth::reference(&opts);
        Data {
            reference,
            reference_landmarks,
            faces: make_faces(&opts, 0..TRAIN + TEST),
        }
    })
}

/// The defaults, with clusters of 25 vertices: on these 15,000-vertex
/// scans that covers the area the thesis's 100 vertices cover at 65,000.
fn params() -> TrainParams {
    TrainParams {
        cluster_size: 25,
        ..TrainParams::default()
    }
}

/// [`params`] with one classifier and no cross-validation, for tests that
/// train models of their own.
fn quick_params() -> TrainParams {
    TrainParams {
        cv_folds: 0,
        train_both: false,
        ..params()
    }
}

fn train_on(faces: &[Face], p: &TrainParams) -> (TrainedModel, TrainReport) {
    let d = data();
    let tf: Vec<TrainingFace> = faces.iter().map(Face::training).collect();
    train(&d.reference, &d.reference_landmarks, &tf, p).unwrap()
}

/// The colour model trained on the first 20 faces, shared by the tests.
fn model() -> &'static (TrainedModel, TrainReport) {
    static M: OnceLock<(TrainedModel, TrainReport)> = OnceLock::new();
    M.get_or_init(|| train_on(&data().faces[..TRAIN], &params()))
}

/// The expert-rule landmarks of a face's ground truth (the control set).
fn control(lm: &Landmarks) -> Landmarks {
    Landmarks(
        lm.0.iter()
            .filter(|(k, _)| !TRAINED.contains(k))
            .map(|(k, v)| (*k, *v))
            .collect(),
    )
}

/// Mean error (mm) per trained landmark over `faces`.
fn errors(
    model: &TrainedModel,
    reference_landmarks: &Landmarks,
    faces: &[Face],
    opts: &DetectOptions,
) -> [f64; 6] {
    let mut e = [0.0; 6];
    for f in faces {
        let det = detect_with(
            model,
            reference_landmarks,
            &f.mesh,
            &f.features,
            &control(&f.landmarks),
            opts,
        )
        .unwrap();
        for (i, n) in TRAINED.iter().enumerate() {
            e[i] += mesh::dist(det.landmarks.get(*n).unwrap(), f.landmarks.get(*n).unwrap());
        }
    }
    e.map(|x| x / faces.len() as f64)
}

fn print_cv(r: &TrainReport) {
    println!("landmark              faces  pos  neg  spread  | MLP tpr0 tpr1 avg | AdaBoost tpr0 tpr1 avg");
    for l in &r.landmarks {
        let f = |c: &Option<facecorpus::learn::CvReport>| {
            c.as_ref().map_or("   -     -     -  ".to_string(), |c| {
                format!(
                    "{:5.1} {:5.1} {:5.1}",
                    100.0 * c.tpr[0],
                    100.0 * c.tpr[1],
                    100.0 * c.average
                )
            })
        };
        println!(
            "{:20} {:5} {:4} {:4} {:6.2}  | {} | {}",
            l.name.as_str(),
            l.faces,
            l.positives,
            l.negatives,
            l.seed_spread_mm,
            f(&l.cv_mlp),
            f(&l.cv_adaboost)
        );
    }
}

fn print_errors(label: &str, e: &[f64; 6]) {
    let cells: Vec<String> = e.iter().map(|x| format!("{x:5.2}")).collect();
    println!("{label:28} {}", cells.join(" "));
}

#[test]
fn same_seed_same_model_bytes_and_file_round_trip() {
    let d = data();
    let p = TrainParams {
        cv_folds: 0,
        ..params()
    };
    let (a, _) = train_on(&d.faces[..8], &p);
    let (b, _) = train_on(&d.faces[..8], &p);
    let bytes = a.to_bytes().unwrap();
    assert_eq!(bytes, b.to_bytes().unwrap());
    // Whatever the thread count.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| train_on(&d.faces[..8], &p).0);
    assert_eq!(
        one.to_bytes().unwrap(),
        bytes,
        "one thread gives the same bytes"
    );
    let other = TrainParams { seed: 7, ..p };
    let (c, _) = train_on(&d.faces[..8], &other);
    assert_ne!(bytes, c.to_bytes().unwrap(), "the seed matters");

    let dir = common::tempdir("trained-model");
    let path = dir.join("model.json");
    a.save(&path).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
    let back = TrainedModel::load(&path).unwrap();
    assert_eq!(back, a);
    assert_eq!(back.to_bytes().unwrap(), bytes, "floats round-trip exactly");
    assert_eq!(a.hash().unwrap(), blake3::hash(&bytes).to_hex().to_string());
}

#[test]
fn detects_held_out_faces_within_the_measured_bound() {
    let d = data();
    let (m, report) = model();
    assert!(report.colour);
    print_cv(report);
    for l in &report.landmarks {
        assert_eq!(l.faces, TRAIN);
        for cv in [&l.cv_mlp, &l.cv_adaboost] {
            let cv = cv.as_ref().unwrap();
            assert_eq!(cv.folds, 10);
            assert!(cv.average > 0.6, "{}: {cv:?}", l.name);
        }
    }
    let test = &d.faces[TRAIN..];
    let mut results = Vec::new();
    for classifier in [ClassifierChoice::Mlp, ClassifierChoice::Adaboost] {
        for pick in [Pick::MaxProbability, Pick::WeightedCentre] {
            let opts = DetectOptions {
                pick,
                classifier,
                ..DetectOptions::of(m)
            };
            let e = errors(m, &d.reference_landmarks, test, &opts);
            print_errors(&format!("test {classifier:?} {pick:?}"), &e);
            results.push(((classifier, pick), e));
        }
    }
    // The default online setting (MLP, weighted centre) is checked against
    // the bound.
    let default = detect(
        m,
        &d.reference_landmarks,
        &test[0].mesh,
        &test[0].features,
        &control(&test[0].landmarks),
    )
    .unwrap();
    assert_eq!(default.details.len(), 6);
    assert!(default.control.len() >= 4);
    let e = &results[1].1;
    for (i, n) in TRAINED.iter().enumerate() {
        assert!(e[i] < BOUND_MM, "{n}: mean error {:.2} mm", e[i]);
    }
}

/// Mean-error bound per landmark on the held-out synthetic faces (mm): the
/// worst landmark measured with MLP and weighted centre (1.77 mm, the right
/// outer eye corner) plus about 15%.
const BOUND_MM: f64 = 2.05;

#[test]
fn colour_free_model_on_uncoloured_faces_and_clear_error_for_colour_model() {
    let d = data();
    let plain: Vec<Face> = d.faces.iter().map(Face::uncoloured).collect();
    let p = TrainParams {
        cv_folds: 0,
        ..params()
    };
    let (m, r) = train_on(&plain[..TRAIN], &p);
    assert!(!r.colour);
    assert!(r.colour_note.as_deref().unwrap().contains("no colours"));
    assert!(!m
        .layout
        .contains(&facecorpus::landmarks::trained::Feature::Hue));
    let e = errors(
        &m,
        &d.reference_landmarks,
        &plain[TRAIN..],
        &DetectOptions::of(&m),
    );
    print_errors("test uncoloured MLP default", &e);
    for (i, n) in TRAINED.iter().enumerate() {
        assert!(e[i] < BOUND_MM, "{n}: mean error {:.2} mm", e[i]);
    }
    // The colour-free model also works on a coloured face (colour unused).
    let f = &d.faces[TRAIN];
    detect(
        &m,
        &d.reference_landmarks,
        &f.mesh,
        &f.features,
        &control(&f.landmarks),
    )
    .unwrap();
    // The colour model refuses an uncoloured face, saying why.
    let (cm, _) = model();
    let g = &plain[TRAIN];
    let err = detect(
        cm,
        &d.reference_landmarks,
        &g.mesh,
        &g.features,
        &control(&g.landmarks),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("colour") && err.contains("without colour"),
        "{err}"
    );
}

#[test]
fn bad_input_is_reported() {
    let d = data();
    let (m, _) = model();
    let f = &d.faces[TRAIN];
    // Three control landmarks are too few.
    let mut few = Landmarks::new();
    for n in [
        LandmarkName::Nasion,
        LandmarkName::Pronasal,
        LandmarkName::Subnasal,
    ] {
        few.insert(n, f.landmarks.get(n).unwrap());
    }
    let e = detect(m, &d.reference_landmarks, &f.mesh, &f.features, &few)
        .unwrap_err()
        .to_string();
    assert!(e.contains("need at least 4"), "{e}");
    // Features of another mesh.
    let g = &d.faces[TRAIN + 1];
    let e = detect(
        m,
        &d.reference_landmarks,
        &f.mesh,
        &g.features,
        &control(&f.landmarks),
    );
    if f.mesh.n_vertices() != g.mesh.n_vertices() {
        assert!(e.unwrap_err().to_string().contains("compute the features"));
    }
    // A different reference.
    let moved = d.reference_landmarks.map(|p| [p[0] + 1.0, p[1], p[2]]);
    let e = detect(m, &moved, &f.mesh, &f.features, &control(&f.landmarks))
        .unwrap_err()
        .to_string();
    assert!(e.contains("model's reference"), "{e}");
    // An AdaBoost-only model has no MLP to use.
    let p = TrainParams {
        classifier: ClassifierChoice::Adaboost,
        ..quick_params()
    };
    let (ada, _) = train_on(&d.faces[..6], &p);
    assert!(ada.landmarks.iter().all(|l| l.mlp.is_none()));
    let opts = DetectOptions {
        classifier: ClassifierChoice::Mlp,
        ..DetectOptions::of(&ada)
    };
    let e = detect_with(
        &ada,
        &d.reference_landmarks,
        &f.mesh,
        &f.features,
        &control(&f.landmarks),
        &opts,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("train_both"), "{e}");
    // Cross-validation needs as many faces as folds.
    let tf: Vec<TrainingFace> = d.faces[..5].iter().map(Face::training).collect();
    let e = train(&d.reference, &d.reference_landmarks, &tf, &params())
        .unwrap_err()
        .to_string();
    assert!(e.contains("cv_folds"), "{e}");
    // A training face without control landmarks names itself.
    let bare = Landmarks(
        d.faces[0]
            .landmarks
            .0
            .iter()
            .filter(|(k, _)| TRAINED.contains(k))
            .map(|(k, v)| (*k, *v))
            .collect(),
    );
    let mut tf: Vec<TrainingFace> = d.faces[1..4].iter().map(Face::training).collect();
    tf.push(TrainingFace {
        landmarks: &bare,
        ..d.faces[0].training()
    });
    let p0 = TrainParams {
        cv_folds: 0,
        ..params()
    };
    let e = train(&d.reference, &d.reference_landmarks, &tf, &p0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("face_000") && e.contains("control"), "{e}");
    // Unknown fields, corrupt files and other versions are refused.
    assert!(serde_json::from_str::<TrainParams>(r#"{"cluster": 5}"#).is_err());
    let dir = common::tempdir("trained-bad");
    let path = dir.join("m.json");
    std::fs::write(&path, b"{not json").unwrap();
    assert!(TrainedModel::load(&path)
        .unwrap_err()
        .to_string()
        .contains("trained landmark model"));
    let mut v = m.clone();
    v.format = 99;
    v.save(&path).unwrap();
    assert!(TrainedModel::load(&path)
        .unwrap_err()
        .to_string()
        .contains("format"));
    let mut broken = m.clone();
    broken.layout.pop();
    assert!(broken.validate().is_err());
}

/// Full-size numbers: 100 training faces of 65,000 vertices, timings, and
/// both picks and classifiers on 20 held-out faces.
#[test]
#[ignore]
fn measure_full_size() {
    let opts = SynthOptions {
        faces: 120,
        scan_vertices: 65_000,
        reference_vertices: 30_000,
        ..SynthOptions::default()
    };
    let (reference, rl) = synth::reference(&opts);
    let t = Instant::now();
    let faces = make_faces(&opts, 0..120);
    println!("prepared 120 faces in {:.1} s", t.elapsed().as_secs_f64());
    let tf: Vec<TrainingFace> = faces[..100].iter().map(Face::training).collect();
    for cv in [0, 10] {
        let p = TrainParams {
            cv_folds: cv,
            ..TrainParams::default()
        };
        let t = Instant::now();
        let (m, r) = train(&reference, &rl, &tf, &p).unwrap();
        println!(
            "train on 100 faces, cv_folds = {cv}: {:.1} s",
            t.elapsed().as_secs_f64()
        );
        if cv > 0 {
            print_cv(&r);
            for classifier in [ClassifierChoice::Mlp, ClassifierChoice::Adaboost] {
                for pick in [Pick::MaxProbability, Pick::WeightedCentre] {
                    let o = DetectOptions {
                        pick,
                        classifier,
                        ..DetectOptions::of(&m)
                    };
                    print_errors(
                        &format!("train {classifier:?} {pick:?}"),
                        &errors(&m, &rl, &faces[..20], &o),
                    );
                    print_errors(
                        &format!("test  {classifier:?} {pick:?}"),
                        &errors(&m, &rl, &faces[100..], &o),
                    );
                }
            }
        }
        for (pick, size) in [
            (Pick::MaxProbability, 100),
            (Pick::WeightedCentre, 100),
            (Pick::WeightedCentre, 1),
        ] {
            let o = DetectOptions {
                pick,
                cluster_size: size,
                ..DetectOptions::of(&m)
            };
            if cv > 0 {
                print_errors(
                    &format!("test cluster {size} {pick:?}"),
                    &errors(&m, &rl, &faces[100..], &o),
                );
            }
            let t = Instant::now();
            for f in &faces[100..] {
                detect_with(&m, &rl, &f.mesh, &f.features, &control(&f.landmarks), &o).unwrap();
            }
            println!(
                "detect {pick:?} cluster {size}: {:.1} ms per face ({} vertices)",
                t.elapsed().as_secs_f64() * 1000.0 / 20.0,
                faces[100].mesh.n_vertices()
            );
        }
    }
}

/// Surrey Face Model re-scans (no colour; control = the model's pronasal,
/// subnasal, nasion, cheilions and pogonion): train on 40, test on 10.
#[test]
#[ignore]
fn measure_surrey_face_model() {
    use facecorpus::synth::scanner::{scan, ScanOptions};
    use facecorpus::synth::sfm::SurreyModel;
    use rand::SeedableRng;
    let model = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2018);
    let raw: Vec<(Mesh, Landmarks)> = (0..50)
        .map(|_| {
            let f = model.random_face(&mut rng);
            let l = model.landmarks(&f);
            (f, l)
        })
        .collect();
    let faces: Vec<Face> = raw
        .into_par_iter()
        .enumerate()
        .map(|(k, (f, l))| {
            let s = scan(
                &f,
                &ScanOptions {
                    target_vertices: 20_000,
                    seed: k as u64,
                    ..Default::default()
                },
            )
            .unwrap();
            prepare(format!("sfm_{k:02}"), s.mesh, l)
        })
        .collect();
    let reference = model.mean_face();
    let rl = model.landmarks(&reference);
    println!(
        "SFM landmarks: {:?}",
        rl.0.keys().map(|k| k.as_str()).collect::<Vec<_>>()
    );
    let tf: Vec<TrainingFace> = faces[..40].iter().map(Face::training).collect();
    let t = Instant::now();
    let (m, r) = train(&reference, &rl, &tf, &params()).unwrap();
    println!(
        "SFM: trained on 40 faces in {:.1} s; colour = {}",
        t.elapsed().as_secs_f64(),
        r.colour
    );
    print_cv(&r);
    for classifier in [ClassifierChoice::Mlp, ClassifierChoice::Adaboost] {
        for pick in [Pick::MaxProbability, Pick::WeightedCentre] {
            let o = DetectOptions {
                pick,
                classifier,
                ..DetectOptions::of(&m)
            };
            print_errors(
                &format!("SFM test {classifier:?} {pick:?}"),
                &errors(&m, &rl, &faces[40..], &o),
            );
        }
    }
    let seed_only = DetectOptions {
        cluster_size: 1,
        ..DetectOptions::of(&m)
    };
    print_errors(
        "SFM test seed only",
        &errors(&m, &rl, &faces[40..], &seed_only),
    );
}

/// Error against cluster size on the small test faces; cluster size 1 is
/// the seed alone (the scan vertex whose warped position is nearest it).
#[test]
#[ignore]
fn measure_cluster_sizes() {
    let d = data();
    let (m, _) = model();
    for size in [1, 10, 25, 50, 100] {
        for classifier in [ClassifierChoice::Mlp, ClassifierChoice::Adaboost] {
            for pick in [Pick::MaxProbability, Pick::WeightedCentre] {
                let o = DetectOptions {
                    pick,
                    classifier,
                    cluster_size: size,
                    recentre: 0,
                };
                print_errors(
                    &format!("{size:3} {classifier:?} {pick:?}"),
                    &errors(m, &d.reference_landmarks, &d.faces[TRAIN..], &o),
                );
            }
        }
    }
}

/// The model trained on `faces` whose control landmarks are face `k`'s
/// ground truth moved by `offset(k)` (mm).
fn train_with_control(
    faces: &[Face],
    offset: impl Fn(usize) -> [f64; 3],
    p: &TrainParams,
) -> TrainedModel {
    let d = data();
    let controls: Vec<Landmarks> = faces
        .iter()
        .enumerate()
        .map(|(k, f)| f.landmarks.map(|v| mesh::add(v, offset(k))))
        .collect();
    let tf: Vec<TrainingFace> = faces
        .iter()
        .zip(&controls)
        .map(|(f, c)| TrainingFace {
            control: Some(c),
            ..f.training()
        })
        .collect();
    train(&d.reference, &d.reference_landmarks, &tf, p)
        .unwrap()
        .0
}

/// The seeds follow the landmarks the spline is fitted on: control points
/// 4 mm to the subject's left of the truth (as a detector's systematic
/// offset would put them) move every seed by about 4 mm the other way in
/// reference space (+x), since the spline is fitted to undo the offset
/// (measured: 4.00 to 4.02 mm, under 0.02 mm across).
#[test]
fn seeds_follow_the_control_landmarks() {
    let d = data();
    let p = quick_params();
    let faces = &d.faces[..TRAIN];
    let truth = train_on(faces, &p).0;
    let moved = train_with_control(faces, |_| [-4.0, 0.0, 0.0], &p);
    for (a, b) in truth.landmarks.iter().zip(&moved.landmarks) {
        let s = mesh::sub(b.seed, a.seed);
        eprintln!("{}: seed moved by {s:.2?}", a.name);
        assert!(
            (s[0] - 4.0).abs() < 0.1 && s[1].abs() < 0.1 && s[2].abs() < 0.1,
            "{}: seed moved by {s:?}, expected about +4 mm in x",
            a.name
        );
    }
}

/// `expert_offsets`: the learnt offset of each expert landmark is the
/// per-axis median of truth minus control over the training faces (one
/// face far off does not move it), applying it moves the landmark and
/// snaps it, and the setting needs detected control.
#[test]
fn expert_offsets_are_medians_and_need_detected_control() {
    let d = data();
    let p = TrainParams {
        control_source: facecorpus::landmarks::trained::ControlSource::Detected,
        expert_offsets: true,
        ..quick_params()
    };
    let faces = &d.faces[..TRAIN];
    // Controls 1 mm left, 2 mm behind and 3 mm below the truth; the last
    // face's are 50 mm off instead.
    let m = train_with_control(
        faces,
        |k| {
            if k + 1 == faces.len() {
                [-50.0, -50.0, -50.0]
            } else {
                [-1.0, -2.0, -3.0]
            }
        },
        &p,
    );
    let names: Vec<LandmarkName> = m.expert_offsets.iter().map(|o| o.name).collect();
    assert_eq!(names, facecorpus::landmarks::trained::EXPERT.to_vec());
    for o in &m.expert_offsets {
        assert_eq!(o.faces, TRAIN);
        assert!(
            mesh::dist(o.offset_mm, [1.0, 2.0, 3.0]) < 1e-9,
            "{}: {:?}",
            o.name,
            o.offset_mm
        );
    }
    // Applying: offset added, then snapped (here onto a plane z = 0).
    let mut l = Landmarks::new();
    l.insert(LandmarkName::Nasion, [5.0, 5.0, 5.0]);
    l.insert(LandmarkName::ExocanthionRight, [7.0, 7.0, 7.0]);
    m.apply_expert_offsets(&mut l, |q| [q[0], q[1], 0.0]);
    assert_eq!(l.get(LandmarkName::Nasion), Some([6.0, 7.0, 0.0]));
    assert_eq!(l.get(LandmarkName::ExocanthionRight), Some([7.0, 7.0, 7.0]));
    // The file keeps them.
    let back =
        TrainedModel::from_bytes(&m.to_bytes().unwrap(), std::path::Path::new("m.json")).unwrap();
    assert_eq!(back.expert_offsets, m.expert_offsets);
    // Without detected control: an error naming the setting.
    let e = train(
        &d.reference,
        &d.reference_landmarks,
        &faces.iter().map(Face::training).collect::<Vec<_>>(),
        &TrainParams {
            control_source: Default::default(),
            ..p
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("control_source"), "{e}");
}

/// `refine`, `relief`, `bands` and `recentre`: expert landmarks moved 2.5 mm
/// off the truth (as a rule's error would put them) are pulled back by
/// their own classifiers, a landmark the face lacks is left out, the model
/// file keeps the refined classifiers, and bad settings are errors that
/// name the key.
#[test]
fn refined_expert_landmarks_move_back_toward_the_truth() {
    use facecorpus::landmarks::trained::{refine, Band};
    let d = data();
    let refined = [
        LandmarkName::Nasion,
        LandmarkName::Subnasal,
        LandmarkName::CheilionRight,
    ];
    let p = TrainParams {
        relief: vec![3.0, 6.0, 10.0],
        recentre: 1,
        refine: refined.to_vec(),
        refine_band: Band {
            alpha: 0.04,
            beta: 0.015,
        },
        bands: [(
            LandmarkName::ExocanthionRight,
            Band {
                alpha: 0.06,
                beta: 0.025,
            },
        )]
        .into_iter()
        .collect(),
        ..quick_params()
    };
    let (m, report) = train_on(&d.faces[..TRAIN], &p);
    let names: Vec<LandmarkName> = m.refined.iter().map(|l| l.name).collect();
    assert_eq!(names, refined.to_vec());
    assert_eq!(report.landmarks.len(), 6 + refined.len());
    let opts = DetectOptions::of(&m);
    let shift = [2.5, 0.0, 0.0];
    let (mut before, mut after) = (0.0, 0.0);
    for f in &d.faces[TRAIN..] {
        let mut moved = control(&f.landmarks);
        for n in refined {
            let q = moved.get(n).unwrap();
            moved.insert(n, mesh::add(q, shift));
        }
        let out = refine(&m, &f.mesh, &f.features, &moved, &opts).unwrap();
        assert_eq!(out.iter().map(|o| o.name).collect::<Vec<_>>(), refined);
        for o in &out {
            let truth = f.landmarks.get(o.name).unwrap();
            before += mesh::dist(moved.get(o.name).unwrap(), truth);
            after += mesh::dist(o.position, truth);
        }
        // A landmark the face lacks is left out.
        let mut lacking = moved.clone();
        lacking.0.remove(&LandmarkName::Subnasal);
        let out = refine(&m, &f.mesh, &f.features, &lacking, &opts).unwrap();
        assert_eq!(out.len(), refined.len() - 1);
    }
    let k = (TEST * refined.len()) as f64;
    let (before, after) = (before / k, after / k);
    eprintln!("refined landmarks: {before:.2} mm before, {after:.2} mm after");
    assert!(after < 0.6 * before, "{before:.2} -> {after:.2} mm");
    // The eye corners and nostrils still come out near the truth.
    let e = errors(&m, &d.reference_landmarks, &d.faces[TRAIN..], &opts);
    print_errors("test, relief and recentre", &e);
    for (i, n) in TRAINED.iter().enumerate() {
        assert!(e[i] < BOUND_MM, "{n}: mean error {:.2} mm", e[i]);
    }
    // The file keeps the refined classifiers; a model whose classifiers do
    // not match its settings is refused.
    let bytes = m.to_bytes().unwrap();
    let back = TrainedModel::from_bytes(&bytes, std::path::Path::new("m.json")).unwrap();
    assert_eq!(back, m);
    let mut broken = m.clone();
    broken.refined.pop();
    let e = broken.validate().unwrap_err().to_string();
    assert!(e.contains("refined"), "{e}");
    // Bad settings name their key.
    let faces: Vec<TrainingFace> = d.faces[..TRAIN].iter().map(Face::training).collect();
    for (bad, key) in [
        (
            TrainParams {
                refine: vec![LandmarkName::AlareLeft],
                ..p.clone()
            },
            "refine",
        ),
        (
            TrainParams {
                refine: vec![LandmarkName::Nasion, LandmarkName::Nasion],
                ..p.clone()
            },
            "refine",
        ),
        (
            TrainParams {
                bands: [(
                    LandmarkName::ExocanthionLeft,
                    Band {
                        alpha: 0.01,
                        beta: 0.02,
                    },
                )]
                .into_iter()
                .collect(),
                ..p.clone()
            },
            "bands.exocanthion_left",
        ),
        (
            TrainParams {
                relief: vec![3.0, -1.0],
                ..p.clone()
            },
            "relief",
        ),
        (
            TrainParams {
                refined_seeds: true,
                refine: Vec::new(),
                ..p.clone()
            },
            "refined_seeds",
        ),
    ] {
        let e = train(&d.reference, &d.reference_landmarks, &faces, &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{key}: {e}");
    }
}

/// The first `layers` array under `v` (an MLP's, single or in an ensemble).
fn first_layers(v: &mut serde_json::Value) -> Option<&mut Vec<serde_json::Value>> {
    match v {
        serde_json::Value::Object(o) => {
            if o.get("layers").is_some_and(|l| l.is_array()) {
                return o.get_mut("layers").and_then(|l| l.as_array_mut());
            }
            o.values_mut().find_map(first_layers)
        }
        serde_json::Value::Array(a) => a.iter_mut().find_map(first_layers),
        _ => None,
    }
}

/// A model file edited by hand (or damaged) is refused on load, the error
/// naming the file and the field: such files had been accepted, and
/// `detect` had then moved 15 landmarks by 7 to 24 mm.
#[test]
fn tampered_model_files_are_refused_naming_the_file_and_the_field() {
    let (m, _) = model();
    let dir = common::tempdir("trained-tampered");
    let good = serde_json::to_value(m).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "empty weights",
            |v| {
                first_layers(&mut v["landmarks"][0]["mlp"]).unwrap()[0]["w"] = serde_json::json!([])
            },
            "landmarks[0].mlp.mlp.layers[0].w",
        ),
        (
            "two outputs",
            |v| {
                let l = first_layers(&mut v["landmarks"][1]["mlp"]).unwrap();
                let last = l.last_mut().unwrap();
                last["outputs"] = serde_json::json!(2);
                let w = last["w"].as_array().unwrap().clone();
                last["w"] = serde_json::Value::Array([w.clone(), w].concat());
                last["b"] = serde_json::json!([0.0, 0.0]);
            },
            "outputs",
        ),
        (
            "no output",
            |v| {
                let l = first_layers(&mut v["landmarks"][1]["mlp"]).unwrap();
                let last = l.last_mut().unwrap();
                last["outputs"] = serde_json::json!(0);
                last["w"] = serde_json::json!([]);
                last["b"] = serde_json::json!([]);
            },
            "landmarks[1]",
        ),
        (
            "mismatched layers",
            |v| {
                let l = first_layers(&mut v["landmarks"][2]["mlp"]).unwrap();
                l.remove(0);
            },
            "layers",
        ),
        (
            "a wider input",
            |v| {
                let l = first_layers(&mut v["landmarks"][3]["mlp"]).unwrap();
                let n = l[0]["inputs"].as_u64().unwrap();
                l[0]["inputs"] = serde_json::json!(n + 1);
            },
            "landmarks[3]",
        ),
        (
            "zero deviation",
            |v| v["landmarks"][0]["standardiser"]["std"][0] = serde_json::json!(0.0),
            "landmarks[0].standardiser.std[0]",
        ),
        (
            "recentre 1e9",
            |v| v["params"]["recentre"] = serde_json::json!(1_000_000_000u64),
            "recentre = 1000000000 is out of range: allowed 0 to 100",
        ),
        (
            "cluster_size 1e9",
            |v| v["params"]["cluster_size"] = serde_json::json!(1_000_000_000u64),
            "cluster_size",
        ),
        (
            "descriptor",
            |v| {
                v["layout"].as_array_mut().unwrap().pop();
            },
            "layout",
        ),
    ];
    for (what, edit, needle) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let path = dir.join(format!("{}.json", what.replace(' ', "_")));
        std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
        let e = TrainedModel::load(&path)
            .err()
            .unwrap_or_else(|| panic!("{what}: accepted"))
            .to_string();
        assert!(
            e.contains(&path.display().to_string()) && e.contains(needle),
            "{what}: expected the file and `{needle}` in: {e}"
        );
    }
    // The untouched model loads.
    let path = dir.join("good.json");
    std::fs::write(&path, serde_json::to_vec(&good).unwrap()).unwrap();
    TrainedModel::load(&path).unwrap();
}
