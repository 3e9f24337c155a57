//! The expert landmark rules (`landmarks::expert`) on synthetic faces,
//! Surrey Face Model re-scans and the real samples' ground truth.
//!
//! Error bounds are the measured errors of these deterministic runs plus
//! about 15 % (and 0.3 mm for the smallest); run with `--nocapture` to see
//! the measurements.

use crate::common;

use facecorpus::frame::FrameTransform;
use facecorpus::geometry::features::{compute_features, FeatureParams, VertexFeatures};
use facecorpus::geometry::normalise::unit_height_scale;
use facecorpus::landmarks::expert::{
    expert_landmarks, hks_steps_used, sanity, ExpertParams, MouthRule, NasionRule, NoseTipRule,
    SlitRule,
};
use facecorpus::landmarks::{LandmarkName, LandmarkName::*, Landmarks};
use facecorpus::mesh::{dist, Mesh};
use facecorpus::synth::scanner::{scan, ScanOptions};
use facecorpus::synth::sfm::SurreyModel;
use facecorpus::synth::{generate_face, SynthOptions};
use rand::SeedableRng;
use std::sync::OnceLock;

struct Case {
    mesh: Mesh,
    features: VertexFeatures,
    mm: f64,
    truth: Landmarks,
}

fn preprocess(mut m: Mesh, truth: Landmarks) -> Case {
    facecorpus::geometry::smooth::taubin(&mut m, &Default::default());
    facecorpus::geometry::spikes::despike(&mut m, &Default::default());
    let features = compute_features(&m, &FeatureParams::default()).unwrap();
    let mm = unit_height_scale(&m).unwrap();
    Case {
        mesh: m,
        features,
        mm,
        truth,
    }
}

/// Synthetic faces 0 and 1 at 20,000 vertices, preprocessed once.
fn synthetic() -> &'static [Case] {
    static C: OnceLock<Vec<Case>> = OnceLock::new();
    C.get_or_init(|| {
        let opts = SynthOptions {
            scan_vertices: 20_000,
            ..Default::default()
        };
        (0..2)
            .map(|k| {
                let f = generate_face(k, &opts).unwrap();
                preprocess(f.scan, f.landmarks)
            })
            .collect()
    })
}

fn model() -> SurreyModel {
    SurreyModel::load(&common::samples().join("sfm"))
        .unwrap_or_else(|e| panic!("the Surrey Face Model is needed: {e}"))
}

/// Surrey model faces 0 and 1, re-scanned at 30,000 vertices.
fn sfm() -> &'static [Case] {
    static C: OnceLock<Vec<Case>> = OnceLock::new();
    C.get_or_init(|| {
        let m = model();
        (0..2u64)
            .map(|s| {
                let face = m.random_face(&mut rand_chacha::ChaCha8Rng::seed_from_u64(s));
                let truth = m.landmarks(&face);
                let opts = ScanOptions {
                    target_vertices: 30_000,
                    seed: 7,
                    ..Default::default()
                };
                preprocess(scan(&face, &opts).unwrap().mesh, truth)
            })
            .collect()
    })
}

/// Checks every landmark of `bounds` (mm) on every case; returns results.
fn check(
    what: &str,
    cases: &[Case],
    params: &ExpertParams,
    strip_colour: bool,
    bounds: &[(LandmarkName, f64)],
) -> Vec<facecorpus::landmarks::expert::ExpertResult> {
    let mut out = Vec::new();
    let mut fails = Vec::new();
    for (k, c) in cases.iter().enumerate() {
        let mut f = c.features.clone();
        if strip_colour {
            f.hsv = None;
        }
        let r = expert_landmarks(&c.mesh, &f, c.mm, params).unwrap();
        for &(n, bound) in bounds {
            let found = r
                .landmarks
                .get(n)
                .unwrap_or_else(|| panic!("{what} {k}: {n} missing: {:?}", r.missing));
            let e = dist(found, c.truth.get(n).unwrap());
            eprintln!("{what} {k}: {n:<16} {e:6.2} mm (bound {bound})");
            if e > bound {
                fails.push(format!(
                    "{what} {k}: {n} is {e:.2} mm off, more than {bound}"
                ));
            }
        }
        out.push(r);
    }
    assert!(fails.is_empty(), "{fails:#?}");
    out
}

#[test]
fn synthetic_faces_with_colour() {
    let r = check(
        "synthetic",
        synthetic(),
        &ExpertParams::default(),
        false,
        &[
            (ForeheadTop, 2.0),
            (Nasion, 2.4),
            (Pronasal, 2.8),
            (Subnasal, 7.3),
            (CheilionRight, 2.0),
            (CheilionLeft, 2.0),
            (Pogonion, 1.8),
            (CervicalRight, 32.0),
            (CervicalLeft, 32.0),
            (CervicalCenter, 6.5),
        ],
    );
    for x in &r {
        assert_eq!(x.mouth, MouthRule::Colour);
        assert!(x.missing.is_empty(), "{:?}", x.missing);
        assert!(
            sanity(&x.landmarks).is_empty(),
            "{:?}",
            sanity(&x.landmarks)
        );
    }
}

#[test]
fn uncoloured_faces_use_the_geometric_mouth_rule() {
    let r = check(
        "synthetic without colour",
        synthetic(),
        &ExpertParams::default(),
        true,
        &[(CheilionRight, 2.1), (CheilionLeft, 2.1), (Pogonion, 2.1)],
    );
    for x in &r {
        assert_eq!(x.mouth, MouthRule::Geometric);
    }
}

#[test]
fn surrey_rescans_have_no_neck() {
    let r = check(
        "sfm",
        sfm(),
        &ExpertParams::default(),
        false,
        &[
            (Nasion, 3.0),
            (Pronasal, 2.3),
            (Subnasal, 5.2),
            // 2.87 mm on face 0 since the rule follows mouth openings (a
            // lip gap the scanner saw through), from at most 2.26 before;
            // the openings cut the Surrey corpus's mean error by half.
            (CheilionRight, 3.3),
            (CheilionLeft, 2.6),
        ],
    );
    for (x, c) in r.iter().zip(sfm()) {
        eprintln!(
            "sfm: chin {:?} truth chin {:?} bounds {:?} scale {:.1}",
            x.landmarks.get(Pogonion),
            c.truth.get(Pogonion),
            c.mesh.bounds(),
            c.mm
        );
        assert_eq!(x.mouth, MouthRule::Geometric, "the re-scans have no colour");
        for n in [CervicalRight, CervicalLeft, CervicalCenter] {
            let why = x
                .missing
                .iter()
                .find(|(m, _)| *m == n)
                .unwrap_or_else(|| panic!("{n} should be missing on a face without neck"));
            assert!(why.1.contains("no neck"), "{n}: {}", why.1);
        }
    }
}

#[test]
fn without_hks_the_hks_rules_are_reported_missing() {
    let c = &synthetic()[0];
    let mut f = c.features.clone();
    f.hks = None;
    let r = expert_landmarks(&c.mesh, &f, c.mm, &ExpertParams::default()).unwrap();
    for n in [CervicalRight, CervicalLeft] {
        assert!(
            r.missing.iter().any(|(m, _)| *m == n),
            "{n}: {:?}",
            r.missing
        );
    }
    // The others do not need HKS (the default nasion rule reads the
    // profile).
    for n in [
        Nasion,
        ForeheadTop,
        Pronasal,
        Subnasal,
        CheilionRight,
        Pogonion,
    ] {
        assert!(r.landmarks.get(n).is_some(), "{n}: {:?}", r.missing);
    }
    let thesis = ExpertParams {
        nasion: NasionRule::Hks,
        ..Default::default()
    };
    let r = expert_landmarks(&c.mesh, &f, c.mm, &thesis).unwrap();
    assert!(
        r.missing.iter().any(|(m, _)| *m == Nasion),
        "{:?}",
        r.missing
    );
    let p = ExpertParams {
        nose_tip: NoseTipRule::RotationInvariant,
        ..Default::default()
    };
    let e = expert_landmarks(&c.mesh, &f, c.mm, &p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("heat-kernel"), "{e}");
}

#[test]
fn the_rules_read_only_the_hks_steps_they_declare() {
    let c = &synthetic()[0];
    let steps = c.features.hks.as_ref().unwrap().times.len();
    assert_eq!(steps, 100);
    assert_eq!(hks_steps_used(&ExpertParams::default(), steps), vec![0]);
    assert_eq!(
        hks_steps_used(&ExpertParams::default(), 0),
        Vec::<usize>::new()
    );
    let inv = ExpertParams {
        nose_tip: NoseTipRule::RotationInvariant,
        ..Default::default()
    };
    assert_eq!(hks_steps_used(&inv, steps), vec![0, 49]);
    let thesis = ExpertParams {
        nasion: NasionRule::Hks,
        slit: SlitRule::Component,
        ..inv
    };
    for (k, p) in [ExpertParams::default(), inv, thesis].iter().enumerate() {
        let used = hks_steps_used(p, steps);
        let mut f = c.features.clone();
        let h = f.hks.as_mut().unwrap();
        for (j, v) in h.values.iter_mut().enumerate() {
            if !used.contains(&(j % steps)) {
                *v = f64::NAN;
            }
        }
        let full = expert_landmarks(&c.mesh, &c.features, c.mm, p).unwrap();
        let kept = expert_landmarks(&c.mesh, &f, c.mm, p).unwrap();
        assert_eq!(
            full, kept,
            "parameters {k}: the rules read an undeclared HKS step"
        );
        // The same with the declared steps alone held, as features read
        // back from their compact form are.
        let mut g = c.features.clone();
        let all = g.hks.take().unwrap();
        let values = (0..c.mesh.n_vertices())
            .flat_map(|v| used.iter().map(move |&s| (v, s)))
            .map(|(v, s)| all.value(v, s))
            .collect();
        g.hks = Some(facecorpus::geometry::hks::Hks {
            times: all.times.clone(),
            steps: used.clone(),
            values,
        });
        let held = expert_landmarks(&c.mesh, &g, c.mm, p).unwrap();
        assert_eq!(
            full, held,
            "parameters {k}: the rules read differently from held steps"
        );
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let c = &synthetic()[0];
    let p = ExpertParams::default();
    for mm in [0.0, -1.0, f64::NAN] {
        let e = expert_landmarks(&c.mesh, &c.features, mm, &p).unwrap_err();
        assert!(e.to_string().contains("mm_per_unit"), "{e}");
    }
    let mut f = c.features.clone();
    f.gaussian.pop();
    let e = expert_landmarks(&c.mesh, &f, c.mm, &p).unwrap_err();
    assert!(e.to_string().contains("do not belong"), "{e}");
    let bad = ExpertParams {
        mouth_below: [0.2, 0.1],
        ..Default::default()
    };
    let e = expert_landmarks(&c.mesh, &c.features, c.mm, &bad).unwrap_err();
    assert!(
        e.to_string().contains("landmarks.expert.mouth_below"),
        "{e}"
    );
    let e: Result<ExpertParams, _> = toml::from_str("tip_vertex = 3");
    assert!(e.is_err(), "unknown keys are refused");
}

fn rotation(yaw: f64, pitch: f64, roll: f64) -> [[f64; 3]; 3] {
    let (a, b, g) = (yaw.to_radians(), pitch.to_radians(), roll.to_radians());
    let rz = [
        [a.cos(), -a.sin(), 0.0],
        [a.sin(), a.cos(), 0.0],
        [0.0, 0.0, 1.0],
    ];
    let rx = [
        [1.0, 0.0, 0.0],
        [0.0, b.cos(), -b.sin()],
        [0.0, b.sin(), b.cos()],
    ];
    let ry = [
        [g.cos(), 0.0, g.sin()],
        [0.0, 1.0, 0.0],
        [-g.sin(), 0.0, g.cos()],
    ];
    let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| {
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    };
    mul(rz, mul(rx, ry))
}

#[test]
fn rotation_invariant_nose_tip_on_rotated_faces() {
    let turns = [(40.0, -25.0, 15.0), (-35.0, 30.0, -20.0)];
    let mut closest_worst: f64 = 0.0;
    for (c, &(y, p, r)) in synthetic().iter().zip(&turns) {
        let rot = rotation(y, p, r);
        let app = |v: [f64; 3]| [0, 1, 2].map(|i| facecorpus::mesh::dot(rot[i], v));
        let mut m = c.mesh.clone();
        m.positions.iter_mut().for_each(|q| *q = app(*q));
        let mut f = c.features.clone();
        f.normals.iter_mut().for_each(|q| *q = app(*q));
        let truth = app(c.truth.get(Pronasal).unwrap());
        let h = unit_height_scale(&m).unwrap();
        let inv = ExpertParams {
            nose_tip: NoseTipRule::RotationInvariant,
            ..Default::default()
        };
        let ri = expert_landmarks(&m, &f, h, &inv).unwrap();
        let e = dist(ri.landmarks.get(Pronasal).unwrap(), truth);
        let rc = expert_landmarks(&m, &f, h, &ExpertParams::default()).unwrap();
        let ec = dist(rc.landmarks.get(Pronasal).unwrap(), truth);
        eprintln!("rotated ({y}, {p}, {r}): rotation invariant {e:.2} mm, closest {ec:.2} mm");
        assert!(e <= 3.0, "rotation-invariant nose tip {e:.2} mm off");
        closest_worst = closest_worst.max(ec);
    }
    assert!(
        closest_worst > 20.0,
        "the closest-to-camera rule should fail on a turned face"
    );
}

fn real(path: &str, landmarks: &str) -> Landmarks {
    let s = common::samples();
    let lf = facecorpus::io::landmarks::read(&s.join(landmarks))
        .unwrap_or_else(|e| panic!("{e}: the real sample data is needed"));
    assert!(s.join(path).is_file(), "missing {}", s.join(path).display());
    // Both samples are +y up, +z toward the viewer (their nose tips have
    // the largest z, their subnasal lies below the nasion in y).
    let f = FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap();
    lf.landmarks.map(|p| f.apply(p))
}

#[test]
fn sanity_accepts_ground_truth_and_catches_swaps() {
    let mut sets: Vec<(String, Landmarks)> = Vec::new();
    for c in synthetic() {
        sets.push(("synthetic".into(), c.truth.clone()));
    }
    let m = model();
    for s in 0..5u64 {
        let face = m.random_face(&mut rand_chacha::ChaCha8Rng::seed_from_u64(s));
        sets.push((format!("sfm {s}"), m.landmarks(&face)));
    }
    sets.push((
        "james".into(),
        real("menpo3d/james.obj", "menpo3d/james.landmarks.json"),
    ));
    sets.push((
        "demo".into(),
        real(
            "meshmonk/DemoFace_10K.obj",
            "meshmonk/DemoFace.landmarks.json",
        ),
    ));
    for (name, l) in &sets {
        assert!(sanity(l).is_empty(), "{name}: {:?}", sanity(l));
        let mut swapped = l.clone();
        let (r, lf) = (l.get(CheilionRight).unwrap(), l.get(CheilionLeft).unwrap());
        swapped.insert(CheilionRight, lf);
        swapped.insert(CheilionLeft, r);
        let p = sanity(&swapped);
        assert!(
            p.iter()
                .any(|m| m.contains("cheilion_right") && m.contains("swapped")),
            "{name}: {p:?}"
        );
        if let (Some(a), Some(b)) = (l.get(Nasion), l.get(Pronasal)) {
            let mut flipped = l.clone();
            flipped.insert(Nasion, b);
            flipped.insert(Pronasal, a);
            assert!(!sanity(&flipped).is_empty(), "{name}: order not checked");
        }
    }
}

/// An open mouth is a hole in the scan; the geometric rule follows its rim
/// to the corners. Surrey model mean face with each expression at full
/// weight, re-scanned at 30,000 vertices. Bounds: the measured errors plus
/// about 15 %.
#[test]
fn an_open_mouth_is_followed_along_its_rim() {
    let m = model();
    let c = vec![0.0; m.components()];
    let params = ExpertParams {
        // A Surrey face is a mask: its mouth lies lower in the unit-height
        // frame than on a scan with a neck (recipes/sfm.toml).
        mouth_below: [0.03, 0.25],
        ..Default::default()
    };
    // (expression, bound in mm): surprise and fear open the mouth widest.
    for (e, bound) in [(5usize, 2.4), (2, 4.7)] {
        let face = m.face(&c, &[(e, 1.0)]);
        let truth = m.landmarks(&face);
        let opts = ScanOptions {
            target_vertices: 30_000,
            seed: 7,
            ..Default::default()
        };
        let case = preprocess(scan(&face, &opts).unwrap().mesh, truth);
        // The scan has a hole between the mouth corners.
        let b = &case.features.boundary;
        let (cr, cl) = (
            case.truth.get(CheilionRight).unwrap(),
            case.truth.get(CheilionLeft).unwrap(),
        );
        let rim = (0..b.len())
            .filter(|&i| {
                let p = case.mesh.positions[i];
                b[i] && p[0] < cr[0] && p[0] > cl[0] && (p[2] - 0.5 * (cr[2] + cl[2])).abs() < 15.0
            })
            .count();
        assert!(
            rim > 20,
            "expression {e}: only {rim} rim vertices between the mouth corners"
        );
        let r = expert_landmarks(&case.mesh, &case.features, case.mm, &params).unwrap();
        assert_eq!(r.mouth, MouthRule::Geometric);
        for (n, t) in [(CheilionRight, cr), (CheilionLeft, cl)] {
            let found = r
                .landmarks
                .get(n)
                .unwrap_or_else(|| panic!("expression {e}: {n} missing: {:?}", r.missing));
            let err = dist(found, t);
            eprintln!("open mouth (expression {e}): {n:<16} {err:6.2} mm (bound {bound})");
            assert!(
                err <= bound,
                "expression {e}: {n} is {err:.2} mm off, more than {bound}"
            );
        }
    }
}

/// `chin_gamma`: with the chin rule aimed at ibug 9 (downward normal only,
/// recipes/sfm.toml), the lower lip's underside, which faces down too, wins
/// on Surrey faces whose mentolabial sulcus is not found, about 30 mm above
/// the chin; the lowness term moves the point to the chin's underside.
/// Faces 7, 52 and 112 of the recipe's data set (two neutral, one with
/// anger). Bounds: the measured errors, with about 15 % to spare.
#[test]
fn a_lowness_term_takes_the_chin_below_the_lower_lip() {
    use facecorpus::synth::sfm::{dataset_face, SfmDatasetOptions};
    let m = model();
    let opts = SfmDatasetOptions {
        model: common::samples().join("sfm"),
        faces: 150,
        scan_vertices: 30_000,
        seed: 1,
        expression_fraction: 0.3,
        ..Default::default()
    };
    let base = ExpertParams {
        mouth_below: [0.03, 0.25],
        slit_stop: 0.45,
        slit_gap: 0.08,
        chin_alpha: 1.0,
        chin_beta: 0.0,
        chin_below: 0.3,
        ..Default::default()
    };
    for k in [7, 52, 112] {
        let f = dataset_face(&m, k, &opts).unwrap();
        let case = preprocess(f.scan, f.landmarks);
        let chin = case.truth.get(Pogonion).unwrap();
        let err = |gamma: f64| {
            let p = ExpertParams {
                chin_gamma: gamma,
                ..base
            };
            let r = expert_landmarks(&case.mesh, &case.features, case.mm, &p).unwrap();
            dist(r.landmarks.get(Pogonion).unwrap(), chin)
        };
        let (without, with) = (err(0.0), err(0.5));
        eprintln!("chin of face {k}: {without:.2} mm without the lowness term, {with:.2} with");
        // Measured 31.25, 31.41, 35.64 mm without; 7.07, 9.11, 6.02 with
        // (the expert rule alone; the learnt offset and the refining
        // classifier come after it in a build).
        assert!(
            without > 26.0,
            "face {k}: {without:.2} mm without the lowness term"
        );
        assert!(with < 10.5, "face {k}: {with:.2} mm with the lowness term");
    }
}
