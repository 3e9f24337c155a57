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

mod common;

use facecorpus::frame::FrameTransform;
use facecorpus::geometry::spatial::SurfaceIndex;
use facecorpus::landmarks::Landmarks;
use facecorpus::measure::{self, Stats};
use facecorpus::mesh::Mesh;
use facecorpus::register::{register, Reference, RegisterParams};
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
    use facecorpus::mesh::{add, cross, scale, sub};
    use facecorpus::register::tps::Alignment;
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
