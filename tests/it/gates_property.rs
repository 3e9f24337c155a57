//! Property: any input the build accepts registers without NaN. Seeded,
//! deterministic random cases (rotated, shifted, scaled and noisy scans;
//! jittered, dropped, swapped, collapsed, collinear and far-off landmarks;
//! rescaled references) go through the build's own path
//! (`Reference::new`, `prepare_mesh`, `register_and_measure` and the
//! quality gates). Every case is either refused with a message or gives a
//! face whose vertices, distances and statistics are all finite.

use facecorpus::landmarks::{LandmarkName, Landmarks};
use facecorpus::mesh::{self, Mesh};
use facecorpus::pipeline::{self, Measured};
use facecorpus::register::gates::{self, GateParams};
use facecorpus::register::{Reference, RegisterParams};
use facecorpus::synth::{self, SynthOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn opts() -> SynthOptions {
    SynthOptions {
        faces: 3,
        scan_vertices: 4_000,
        reference_vertices: 1_500,
        seed: 9,
        ..Default::default()
    }
}

/// A rotation about z by `a` radians then about x by `b`.
fn rotate(p: [f64; 3], a: f64, b: f64) -> [f64; 3] {
    let (s, c) = a.sin_cos();
    let q = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]];
    let (s, c) = b.sin_cos();
    [q[0], c * q[1] - s * q[2], s * q[1] + c * q[2]]
}

/// What the case does to the scan and its landmarks, from `rng`.
fn perturb(rng: &mut ChaCha8Rng, scan: &mut Mesh, lm: &mut Landmarks) -> String {
    let mut what = Vec::new();
    let kind = rng.random_range(0..10);
    match kind {
        0 => what.push("untouched".to_string()),
        1 => {
            let (a, b) = (rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
            let t = [
                rng.random_range(-2000.0..2000.0),
                rng.random_range(-2000.0..2000.0),
                rng.random_range(-2000.0..2000.0),
            ];
            let f = |p: [f64; 3]| mesh::add(rotate(p, a, b), t);
            scan.positions.iter_mut().for_each(|p| *p = f(*p));
            *lm = lm.map(f);
            what.push(format!("rigid a={a:.2} b={b:.2} t={t:.0?}"));
        }
        2 => {
            let s = 10f64.powf(rng.random_range(-1.0..1.0));
            scan.positions
                .iter_mut()
                .for_each(|p| *p = mesh::scale(*p, s));
            *lm = lm.map(|p| mesh::scale(p, s));
            what.push(format!("scaled {s:.3}"));
        }
        3 => {
            let sigma = [0.5, 3.0, 15.0, 60.0][rng.random_range(0..4)];
            *lm = lm.map(|p| {
                mesh::add(
                    p,
                    [
                        rng.random_range(-sigma..sigma),
                        rng.random_range(-sigma..sigma),
                        rng.random_range(-sigma..sigma),
                    ],
                )
            });
            what.push(format!("landmarks jittered {sigma} mm"));
        }
        4 => {
            // Left and right swapped.
            let swapped = Landmarks(lm.0.iter().map(|(n, p)| (n.mirror(), *p)).collect());
            *lm = swapped;
            what.push("left and right swapped".into());
        }
        5 => {
            let p = *lm.0.values().next().unwrap();
            let keep = rng.random_range(0..lm.len());
            let mut k = 0;
            *lm = lm.map(|q| {
                k += 1;
                if k > keep {
                    mesh::add(p, [rng.random_range(-1e-3..1e-3), 0.0, 0.0])
                } else {
                    q
                }
            });
            what.push(format!("all but {keep} landmarks at one point"));
        }
        6 => {
            *lm = lm.map(|p| [p[0], 0.3 * p[0] + 100.0, -0.2 * p[0] + 50.0]);
            what.push("landmarks on a line".into());
        }
        7 => {
            let d = 10f64.powf(rng.random_range(1.0..6.0));
            *lm = lm.map(|p| mesh::add(p, [d, 0.0, 0.0]));
            what.push(format!("landmarks {d:.0} mm away"));
        }
        8 => {
            let d = 10f64.powf(rng.random_range(1.0..4.0));
            scan.positions
                .iter_mut()
                .for_each(|p| *p = mesh::add(*p, [0.0, 0.0, d]));
            what.push(format!("scan shifted {d:.0} mm"));
        }
        _ => {
            let keep = rng.random_range(3..=lm.len());
            let names: Vec<LandmarkName> = lm.0.keys().copied().collect();
            let mut kept = Landmarks::new();
            for n in names.into_iter().take(keep) {
                kept.insert(n, lm.get(n).unwrap());
            }
            *lm = kept;
            what.push(format!("{keep} landmarks kept"));
        }
    }
    if rng.random_bool(0.3) {
        let sigma = rng.random_range(0.0..2.0);
        for p in &mut scan.positions {
            p[0] += rng.random_range(-sigma..sigma);
            p[2] += rng.random_range(-sigma..sigma);
        }
        what.push(format!("noise {sigma:.2} mm"));
    }
    what.join(", ")
}

#[test]
fn any_accepted_input_registers_without_nan() {
    let o = opts();
    let (ref_mesh, ref_lm) = synth::reference(&o);
    let faces: Vec<_> = (0..o.faces)
        .map(|k| synth::generate_face(k, &o).unwrap())
        .collect();
    let params = RegisterParams::default();
    let gates = GateParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(20261217);
    let (mut published, mut refused, mut untouched) = (0, 0, 0);
    for case in 0..60 {
        // The reference: as generated, or rescaled (units).
        let s = [1.0, 1.0, 1.0, 1e-4, 1e3, 1e300][rng.random_range(0..6)];
        let rm = Mesh::new(
            ref_mesh
                .positions
                .iter()
                .map(|p| mesh::scale(*p, s))
                .collect(),
            ref_mesh.triangles.clone(),
        );
        let reference =
            match Reference::new(rm, ref_lm.map(|p| mesh::scale(p, s)), params.refit.samples) {
                Ok(r) => r,
                Err(e) => {
                    assert!(
                        s != 1.0,
                        "case {case}: the generated reference was refused: {e}"
                    );
                    refused += 1;
                    continue;
                }
            };
        let anchors = facecorpus::landmarks::anchor(&reference.landmarks, &reference.mesh).unwrap();
        let f = &faces[case % faces.len()];
        let (mut scan, mut lm) = (f.scan.clone(), f.landmarks.clone());
        let what = perturb(&mut rng, &mut scan, &mut lm);
        let path = Path::new("case.off");
        let Ok(prepared) = pipeline::prepare_mesh(scan, lm, &Default::default(), path) else {
            refused += 1;
            continue;
        };
        let prepared = pipeline::smooth_stage(prepared, &Default::default());
        let measured = pipeline::register_and_measure(
            &params, &gates, &reference, &anchors, &prepared, None, None, path,
        );
        let r = match measured {
            Err(_) | Ok(Measured::Refused(..)) => {
                refused += 1;
                continue;
            }
            Ok(Measured::Face(r)) => r,
        };
        let failures = gates::check(&r.summary.gates, &gates);
        if !failures.is_empty() {
            refused += 1;
            continue;
        }
        published += 1;
        untouched += usize::from(what == "untouched" && s == 1.0);
        let bad = r
            .shape
            .positions
            .iter()
            .flatten()
            .filter(|c| !c.is_finite())
            .count();
        assert_eq!(
            bad, 0,
            "case {case} ({what}, reference x{s}): {bad} non-finite coordinates published"
        );
        assert!(
            r.shape.distance.iter().all(|d| !d.is_infinite()),
            "case {case} ({what})"
        );
        // A step's statistics are finite, or honestly empty (n = 0, NaN);
        // the last step measured something.
        for st in &r.summary.steps {
            let v = st.surface;
            assert!(
                (v.n > 0
                    && [v.mean, v.median, v.p95, v.max]
                        .iter()
                        .all(|x| x.is_finite()))
                    || (v.n == 0 && v.mean.is_nan()),
                "case {case} ({what}): step statistics {v:?}"
            );
        }
        assert!(
            r.summary.steps.last().unwrap().surface.n > 0,
            "case {case} ({what})"
        );
        let sg = r.summary.gates.shape.unwrap();
        assert!(
            sg.distance_mean_mm.is_finite() && sg.scale.is_finite() && sg.area_ratio.is_finite(),
            "case {case} ({what}): {sg:?}"
        );
    }
    println!("{published} published, {refused} refused, {untouched} untouched published");
    // Not vacuous: good inputs are accepted, broken ones refused.
    assert!(
        published >= 10 && refused >= 10,
        "{published} published, {refused} refused"
    );
    assert!(untouched >= 1, "no untouched case was published");
}

/// Prints the range of every gate metric over the accepted faces of the
/// corpora listed in `FACECORPUS_CORPORA` (comma-separated folders), all
/// faces and the test split apart (`schemas/recipe.md`, `[gates]`):
/// `FACECORPUS_CORPORA=demo-corpus,sfm-corpus cargo test --release --test
/// gates_property -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_gate_metrics() {
    use facecorpus::release::read::Columns;
    let list = std::env::var("FACECORPUS_CORPORA").expect("set FACECORPUS_CORPORA");
    let cols = [
        "gate_landmark_scale",
        "gate_landmark_flatness",
        "gate_landmark_handedness",
        "gate_landmark_off_scan_mm",
        "gate_nonfinite_vertices",
        "gate_coverage",
        "gate_ray_hit_share",
        "gate_scale",
        "gate_area_ratio",
        "gate_flipped_share",
        "gate_handedness",
        "gate_distance_mean_mm",
    ];
    for dir in list.split(',') {
        let t = Columns::read(&Path::new(dir).join("faces.parquet"), &[]).unwrap();
        let status = t.text("status").unwrap();
        let split = t.text("split").unwrap();
        let failed = t.str("gates_failed").unwrap();
        let reason = t.str("reason").unwrap();
        let ok = status.iter().filter(|s| *s == "ok").count();
        println!("{dir}: {} faces, {ok} ok", status.len());
        for (i, f) in failed.iter().enumerate() {
            if let Some(f) = f {
                println!("  gates rejected row {i}: {f}: {:?}", reason[i]);
            }
        }
        for c in cols {
            let v: Vec<Option<f64>> = if c == "gate_nonfinite_vertices" {
                t.u32(c)
                    .unwrap()
                    .into_iter()
                    .map(|x| x.map(f64::from))
                    .collect()
            } else {
                t.f64(c).unwrap()
            };
            let range = |test_only: bool| {
                let xs: Vec<f64> = v
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| status[*i] == "ok" && (!test_only || split[*i] == "test"))
                    .filter_map(|(_, x)| *x)
                    .collect();
                let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                format!("{lo:.4} .. {hi:.4} ({} values)", xs.len())
            };
            println!("  {c:<28} all {}   test {}", range(false), range(true));
        }
    }
}
