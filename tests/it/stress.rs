//! The stress benchmark's faces (`src/synth/stress.rs`, `recipes/stress.toml`):
//! their identities are held out from every training recipe's, each
//! variation differs from the baseline as its documentation states (and
//! only so), the generator is deterministic at any thread count; and the
//! real scans `james.obj` (12 landmarks) and `DemoFace_10K.obj` (5) are
//! scored by today's detector against bounds from measurement.

use crate::common;

use facecorpus::landmarks::expert::ExpertParams;
use facecorpus::landmarks::{LandmarkName, LandmarkName::*};
use facecorpus::mesh::{dist, Mesh};
use facecorpus::recipe::Plan;
use facecorpus::single::{score_real_scan, RealScore, REAL_SCANS};
use facecorpus::synth::sfm::{self, SfmDatasetOptions, SurreyModel};
use facecorpus::synth::stress::{self, StressFace, StressOptions, StressSource, Variation};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn recipe(name: &str) -> Plan {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recipes")
        .join(name);
    Plan::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `recipes/stress.toml`'s settings, with the Surrey model from the sample
/// data and `faces` faces per variation.
fn stress_opts(faces: usize) -> StressOptions {
    StressOptions {
        model: common::samples().join("sfm"),
        faces,
        ..recipe("stress.toml").stress
    }
}

fn model() -> SurreyModel {
    SurreyModel::load(&common::samples().join("sfm")).unwrap()
}

fn face(opts: &StressOptions, v: Variation, k: usize) -> StressFace {
    stress::stress_face(opts, v, k).unwrap_or_else(|e| panic!("{}: {e}", v.as_str()))
}

fn rms(a: &Mesh, b: &Mesh) -> f64 {
    assert_eq!(a.n_vertices(), b.n_vertices());
    let s: f64 = a
        .positions
        .iter()
        .zip(&b.positions)
        .map(|(p, q)| dist(*p, *q).powi(2))
        .sum();
    (s / a.n_vertices() as f64).sqrt()
}

#[test]
fn held_out_identities_are_none_of_the_training_recipes() {
    let opts = stress_opts(100);
    let held_out: BTreeSet<u64> = (0..opts.faces).map(|k| opts.identity_seed(k)).collect();
    assert_eq!(held_out.len(), opts.faces, "identity seeds repeat");
    // Every training recipe's identity seeds.
    let sfm_plan = recipe("sfm.toml");
    let mut training: Vec<(String, u64)> = (0..sfm_plan.sfm.faces)
        .map(|k| {
            (
                format!("sfm.toml face {k}"),
                sfm::identity_seed(sfm_plan.sfm.seed, k),
            )
        })
        .collect();
    for name in ["synth150.toml", "demo.toml"] {
        let p = recipe(name);
        training.extend((0..p.synth.faces).map(|k| {
            (
                format!("{name} face {k}"),
                facecorpus::synth::identity_seed(p.synth.seed, k),
            )
        }));
    }
    assert!(training.len() >= 150 + 150 + 24);
    for (who, s) in &training {
        assert!(
            !held_out.contains(s),
            "{who} has a stress identity's seed {s}"
        );
    }
    // And the shapes: the first stress faces' model faces lie far from every
    // training face of recipes/sfm.toml (same topology, vertex by vertex).
    let m = model();
    let train_opts = SfmDatasetOptions {
        seed: sfm_plan.sfm.seed,
        ..sfm_plan.sfm.clone()
    };
    let train: Vec<Mesh> = (0..sfm_plan.sfm.faces)
        .map(|k| {
            let (c, e) = sfm::dataset_identity(&m, k, &train_opts);
            m.face(&c, e.as_slice())
        })
        .collect();
    let small = stress_opts(3);
    for k in 0..small.faces {
        let f = face(&small, Variation::Baseline, k);
        let nearest = train
            .iter()
            .map(|t| rms(t, &f.truth))
            .fold(f64::INFINITY, f64::min);
        // Two independent N(0, 1) identities differ by several mm RMS.
        assert!(
            nearest > 1.0,
            "stress face {k} is {nearest:.3} mm RMS from a training face"
        );
    }
}

#[test]
fn the_stress_recipe_uses_the_surrey_recipes_detector() {
    let (s, t) = (recipe("stress.toml"), recipe("sfm.toml"));
    assert_eq!(s.expert, t.expert, "[landmarks.expert] differs");
    assert_eq!(s.train, t.train, "[train] differs");
    assert_eq!(s.registration_landmarks, t.registration_landmarks);
    assert_eq!(s.model, t.model, "the stress recipe names another model");
    assert!(s.trained);
    // The baseline is the Surrey recipe's scanner: its [input.sfm] is the
    // defaults the generator starts from.
    let base = SfmDatasetOptions::default();
    assert_eq!(
        SfmDatasetOptions {
            model: base.model.clone(),
            faces: base.faces,
            seed: base.seed,
            ..t.sfm.clone()
        },
        base
    );
    // Every face is a test face; the benchmark never trains.
    assert_eq!(s.split.test_fraction, 1.0);
    assert_eq!(s.stress.source, StressSource::Sfm);
}

/// How many distinct values `f` takes over the vertices (to 1e-6).
fn distinct(m: &Mesh, f: impl Fn([f64; 3]) -> f64) -> usize {
    m.positions
        .iter()
        .map(|p| (f(*p) * 1e6).round() as i64)
        .collect::<BTreeSet<_>>()
        .len()
}

fn bbox(m: &Mesh) -> ([f64; 3], [f64; 3]) {
    m.positions.iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(lo, hi), p| {
            (
                [0, 1, 2].map(|i| lo[i].min(p[i])),
                [0, 1, 2].map(|i| hi[i].max(p[i])),
            )
        },
    )
}

#[test]
fn each_variation_differs_from_the_baseline_as_stated() {
    let opts = stress_opts(2);
    for k in 0..opts.faces {
        let base = face(&opts, Variation::Baseline, k);
        let nb = base.scan.n_vertices();
        assert!((28_500..=31_500).contains(&nb), "baseline {nb} vertices");
        assert!(base.record.pose.is_none() && base.record.holes.is_empty());
        let get = |v| face(&opts, v, k);

        // Density: the vertex count, within 10 %; the same identity.
        for (v, n) in [
            (Variation::Density8k, stress::DENSITIES.0),
            (Variation::Density80k, stress::DENSITIES.1),
        ] {
            let f = get(v);
            let got = f.scan.n_vertices() as f64;
            assert!(
                (got / n as f64 - 1.0).abs() < 0.1,
                "{}: {got} vertices, not about {n}",
                v.as_str()
            );
            assert_eq!(f.truth.positions, base.truth.positions);
            assert_eq!(f.landmarks, base.landmarks);
        }

        // Pose: a rotation of at most 20 degrees and a shift of at most
        // 40 mm, applied to the truth and the landmarks alike.
        let f = get(Variation::Pose);
        let p = f.record.pose.expect("a pose");
        assert!(p.angle_deg > 0.0 && p.angle_deg <= stress::POSE_MAX_DEG);
        assert!(facecorpus::mesh::norm(p.translation) <= stress::POSE_MAX_MM + 1e-9);
        for (a, b) in f.truth.positions.iter().zip(&base.truth.positions) {
            assert!(dist(*a, p.apply(*b)) < 1e-9);
        }
        for n in LandmarkName::ALL {
            if let Some(b) = base.landmarks.get(n) {
                let a = f.landmarks.get(n).unwrap();
                assert!(dist(a, p.apply(b)) < 1e-9, "{}", n.as_str());
            }
        }
        // The truth really moved: the largest displacement over the face.
        let moved = f
            .truth
            .positions
            .iter()
            .zip(&base.truth.positions)
            .map(|(a, b)| dist(*a, *b))
            .fold(0.0, f64::max);
        assert!(moved > 1.0, "pose moved the face by {moved:.2} mm only");

        // Orthographic: rays parallel to y on a grid, so x and z take few
        // values (noise and spikes move along y); the cylinder's do not.
        let f = get(Variation::Orthographic);
        let (ox, bx) = (distinct(&f.scan, |p| p[0]), distinct(&base.scan, |p| p[0]));
        assert!(
            ox < 1_000 && bx > 10 * ox,
            "orthographic x {ox}, baseline {bx}"
        );
        assert_eq!(f.truth.positions, base.truth.positions);

        // Pinhole: every vertex on a ray through the camera 500 mm in front
        // of the face (so x over the depth below it takes few values), and
        // the sides cut off.
        let f = get(Variation::Pinhole);
        let (lo, hi) = bbox(&base.truth);
        let cam = [0.5 * (lo[0] + hi[0]), hi[1] + 500.0];
        let u = |p: [f64; 3]| (p[0] - cam[0]) / (cam[1] - p[1]);
        let (pu, bu) = (distinct(&f.scan, u), distinct(&base.scan, u));
        // Spikes (thrown along +y, not along the ray) add a few values.
        assert!(pu < 1_500 && bu > 10 * pu, "pinhole u {pu}, baseline {bu}");
        let (plo, phi) = bbox(&f.scan);
        let (blo, bhi) = bbox(&base.scan);
        assert!(
            phi[0] - plo[0] < 0.85 * (bhi[0] - blo[0]),
            "the pinhole frame does not cut the sides: {:.1} against {:.1} mm",
            phi[0] - plo[0],
            bhi[0] - blo[0]
        );

        // Noise: the same rays and draws at three times the sigma, so each
        // vertex moves by 0.2 |z| mm along its ray (median 0.135 mm).
        let f = get(Variation::Noise);
        assert_eq!(f.scan.n_vertices(), nb);
        let mut d: Vec<f64> = f
            .scan
            .positions
            .iter()
            .zip(&base.scan.positions)
            .map(|(a, b)| dist(*a, *b))
            .collect();
        d.sort_by(f64::total_cmp);
        let median = d[d.len() / 2];
        assert!(
            (0.11..0.16).contains(&median),
            "noise: median shift {median:.3} mm"
        );

        // Spikes: the same rays; vertices thrown forward near the eyes, the
        // nose tip and both mouth corners (the baseline's only near the eyes).
        let f = get(Variation::Spikes);
        assert_eq!(f.scan.n_vertices(), nb);
        let thrown: Vec<[f64; 3]> = f
            .scan
            .positions
            .iter()
            .zip(&base.scan.positions)
            .filter(|(a, b)| a[1] - b[1] > 1.0)
            .map(|(_, b)| *b)
            .collect();
        assert!(thrown.len() >= 30, "{} spiked vertices", thrown.len());
        let lm = &base.landmarks;
        for n in [Pronasal, CheilionRight, CheilionLeft] {
            let c = lm.get(n).unwrap();
            let near = thrown.iter().filter(|p| dist(**p, c) < 6.0).count();
            assert!(near >= 3, "{}: {near} spikes near it", n.as_str());
        }

        // Holes: one near an eye corner, a nostril and a mouth corner; no
        // scan vertex left inside one (but the baseline has many there).
        let f = get(Variation::Holes);
        assert_eq!(f.record.holes.len(), 3);
        let mut cut = 0;
        let regions: [&[LandmarkName]; 3] = [
            &[
                ExocanthionRight,
                EndocanthionRight,
                EndocanthionLeft,
                ExocanthionLeft,
            ],
            &[AlareRight, AlareLeft],
            &[CheilionRight, CheilionLeft],
        ];
        for ((c, r), names) in f.record.holes.iter().zip(regions) {
            let (lo, hi) = stress::HOLE_RADIUS_MM;
            assert!((lo..=hi).contains(r));
            let near = names
                .iter()
                .map(|n| dist(*c, lm.get(*n).unwrap()))
                .fold(f64::INFINITY, f64::min);
            assert!(
                near <= stress::HOLE_OFFSET_MM + 1e-9,
                "hole {near:.2} mm from its landmark"
            );
            // Vertices lie within 1 mm of their true surface point (noise
            // 0.1 mm), spikes aside.
            let inside =
                |m: &Mesh, r: f64| m.positions.iter().filter(|p| dist(**p, *c) < r).count();
            assert_eq!(inside(&f.scan, r - 1.0), 0, "vertices left in a hole");
            // (A centre may lie off the surface, so one hole can be small.)
            cut += inside(&base.scan, *r);
        }
        assert!(cut >= 30, "the holes cut {cut} baseline vertices only");
        assert!(f.scan.n_vertices() < nb);

        // Expression: a strong one, on the same identity.
        let f = get(Variation::Expression);
        let (e, w) = f.record.expression.expect("an expression");
        assert!(e < model().expressions());
        let (lo, hi) = stress::EXPRESSION_WEIGHT;
        assert!((lo..=hi).contains(&w), "weight {w}");
        let moved = f
            .truth
            .positions
            .iter()
            .zip(&base.truth.positions)
            .map(|(a, b)| dist(*a, *b))
            .fold(0.0, f64::max);
        assert!(moved > 3.0, "the expression moved the face {moved:.2} mm");
        assert_eq!(f.record.identity_seed, base.record.identity_seed);
    }
}

#[test]
fn the_synthetic_source_holds_out_its_identities_too() {
    let opts = StressOptions {
        source: StressSource::Synth,
        faces: 1,
        variations: Some(vec![Variation::Baseline, Variation::Pose]),
        ..stress_opts(1)
    };
    let base = face(&opts, Variation::Baseline, 0);
    let pose = face(&opts, Variation::Pose, 0);
    let p = pose.record.pose.unwrap();
    for n in LandmarkName::ALL {
        if let Some(b) = base.landmarks.get(n) {
            assert!(dist(pose.landmarks.get(n).unwrap(), p.apply(b)) < 1e-9);
        }
    }
    // Its identity is none of synth150.toml's.
    let plan = recipe("synth150.toml");
    for k in 0..plan.synth.faces {
        let t =
            facecorpus::synth::face::landmarks(&facecorpus::synth::identity(plan.synth.seed, k));
        let d = LandmarkName::ALL
            .into_iter()
            .filter_map(|n| Some(dist(t.get(n)?, base.landmarks.get(n)?)))
            .fold(0.0, f64::max);
        assert!(d > 0.5, "synth150 face {k} has the stress identity");
    }
}

fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (p.file_name().unwrap().into(), std::fs::read(&p).unwrap())
        })
        .collect();
    v.sort();
    v
}

#[test]
fn the_benchmark_is_byte_identical_at_any_thread_count() {
    let opts = stress_opts(1);
    let dir = common::tempdir("stress-determinism");
    let mut outs = Vec::new();
    for threads in [1, 2] {
        let d = dir.join(format!("t{threads}"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let n = pool.install(|| stress::write_dataset(&d, &opts)).unwrap();
        assert_eq!(n, Variation::ALL.len());
        outs.push(files(&d));
    }
    // Scan, landmarks and truth per face, the reference and its landmarks,
    // and variations.json.
    assert_eq!(outs[0].len(), 3 * Variation::ALL.len() + 3);
    for ((na, a), (nb, b)) in outs[0].iter().zip(&outs[1]) {
        assert_eq!(na, nb);
        assert!(a == b, "{} differs between 1 and 2 threads", na.display());
    }
    // Every face's variation reads back from its name.
    for (name, _) in &outs[0] {
        let s = name.to_str().unwrap();
        if let Some(stem) = s.strip_suffix(".landmarks.json") {
            if stem != "reference" {
                assert!(stress::variation_of(stem).is_some(), "{stem}");
            }
        }
    }
}

/// The errors (mm) of a real scan's landmarks, in the file's order.
fn errors(s: &RealScore) -> Vec<(LandmarkName, Option<f64>)> {
    s.offsets.iter().map(|(n, _)| (*n, s.error(*n))).collect()
}

fn check_bounds(name: &str, s: &RealScore, bounds: &[(LandmarkName, f64)]) {
    let e = errors(s);
    eprintln!("{name}: {e:?}");
    for (n, b) in bounds {
        let got = e
            .iter()
            .find(|(m, _)| m == n)
            .and_then(|(_, x)| *x)
            .unwrap_or_else(|| panic!("{name}: {} not detected", n.as_str()));
        assert!(
            got <= *b,
            "{name}: {} {got:.2} mm, bound {b} mm",
            n.as_str()
        );
    }
}

/// The expert rules alone (no model), with the Surrey recipe's thresholds,
/// on the two real scans. The bounds are today's measured errors plus
/// about 10 % (and 0.3 mm): they document where the rules stand on scans
/// unlike their development data and catch a regression; they are not the
/// issue's targets (5 mm on every landmark).
#[test]
fn real_scans_with_the_expert_rules_alone() {
    let samples = common::samples();
    let expert = recipe("sfm.toml").expert;
    let james = score_real_scan(&samples, &REAL_SCANS[0], None, &expert).unwrap();
    assert_eq!(james.offsets.len(), 12);
    let demo = score_real_scan(&samples, &REAL_SCANS[1], None, &expert).unwrap();
    assert_eq!(demo.offsets.len(), 5);
    // Measured (mm): nasion 3.18, pronasal 2.68, subnasal 1.71, mouth
    // corners 3.08 / 4.12, chin 23.6 (the Surrey "pogonion" is the menton).
    // Before the seventh session the pronasal was 3.07 and the left mouth
    // corner 1.88: spike removal then ran after the smoothing with the
    // thesis's curvature band, which filters the most curved clean
    // vertices every round; it now runs before the smoothing and moves
    // only 7 vertices of james, none near the mouth (docs/spikes.md). That
    // the band's filtering of the lips made the difference is likely, not
    // shown.
    check_bounds(
        "james",
        &james,
        &[
            (Nasion, 3.8),
            (Pronasal, 3.7),
            (Subnasal, 2.2),
            (CheilionRight, 3.7),
            (CheilionLeft, 4.8),
            (Pogonion, 26.2),
        ],
    );
    // Measured: pronasal 1.75, mouth corners 13.3 / 7.4: the Surrey
    // recipe's mouth band (searched down to 0.25, a long slit gap) is
    // wrong for this scan.
    check_bounds(
        "DemoFace_10K",
        &demo,
        &[(Pronasal, 2.2), (CheilionRight, 15.0), (CheilionLeft, 8.5)],
    );
    // The thesis's thresholds: the same but for the mouth corners (james
    // 1.93 / 1.88, DemoFace 1.74 / 1.89) and the chin (james 38.9).
    let d = ExpertParams::default();
    let james = score_real_scan(&samples, &REAL_SCANS[0], None, &d).unwrap();
    let demo = score_real_scan(&samples, &REAL_SCANS[1], None, &d).unwrap();
    check_bounds(
        "james, default thresholds",
        &james,
        &[
            (Nasion, 3.8),
            (Pronasal, 3.7),
            (Subnasal, 2.2),
            (CheilionRight, 2.4),
            (CheilionLeft, 2.4),
            (Pogonion, 43.0),
        ],
    );
    check_bounds(
        "DemoFace_10K, default thresholds",
        &demo,
        &[(Pronasal, 2.2), (CheilionRight, 2.2), (CheilionLeft, 2.4)],
    );
    // The rules alone find no eye corner or nostril (the model's).
    for s in [&james, &demo] {
        for (n, e) in errors(s) {
            if matches!(
                n,
                ExocanthionRight
                    | EndocanthionRight
                    | EndocanthionLeft
                    | ExocanthionLeft
                    | AlareRight
                    | AlareLeft
            ) {
                assert!(e.is_none(), "{} found without a model", n.as_str());
            }
        }
    }
}

/// The same scans with the Surrey recipe's trained model, the detector
/// recipes/stress.toml evaluates. Needs the model: `build-corpus train
/// recipes/sfm.toml` writes it to `sfm-corpus/landmark-model.json` (or set
/// `FACECORPUS_SFM_MODEL`), which takes minutes; hence ignored by default:
/// `cargo test --release --test stress real_scans_with_the_surrey_model -- --ignored`.
/// The bounds are today's measured errors plus about 10 % (and 0.3 mm):
/// they document today's state (far from the 5 mm target) and
/// catch regressions.
#[test]
#[ignore]
fn real_scans_with_the_surrey_model() {
    let model = std::env::var_os("FACECORPUS_SFM_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|| recipe("sfm.toml").model);
    assert!(
        model.is_file(),
        "no Surrey landmark model at {}: run `build-corpus train recipes/sfm.toml` or set FACECORPUS_SFM_MODEL",
        model.display()
    );
    let samples = common::samples();
    let expert = recipe("sfm.toml").expert;
    let james = score_real_scan(&samples, &REAL_SCANS[0], Some(&model), &expert).unwrap();
    let demo = score_real_scan(&samples, &REAL_SCANS[1], Some(&model), &expert).unwrap();
    assert_eq!(james.offsets.len(), 12);
    assert_eq!(demo.offsets.len(), 5);
    // Measured (mm, docs/landmarks-stress.md): nasion 2.81, pronasal 1.20,
    // subnasal 4.11, mouth corners 0.83 / 6.71, chin 24.98, outer eye
    // corners 30.56 / 7.63, inner 14.18 / 20.34, nostrils 2.98 / 7.62. Every
    // landmark of the file is detected (check_bounds fails on a missing one).
    check_bounds(
        "james",
        &james,
        &[
            (Nasion, 3.4),
            (Pronasal, 1.7),
            (Subnasal, 4.9),
            (CheilionRight, 1.3),
            (CheilionLeft, 7.7),
            (Pogonion, 27.8),
            (ExocanthionRight, 34.0),
            (EndocanthionRight, 16.0),
            (EndocanthionLeft, 22.7),
            (ExocanthionLeft, 8.7),
            (AlareRight, 3.6),
            (AlareLeft, 8.7),
        ],
    );
    // Measured: pronasal 0.31, mouth corners 10.15 / 9.22, inner eye
    // corners 21.86 / 20.77 (the expert rules alone, with the thesis's
    // thresholds, put the mouth corners within 1.9 mm: see above).
    check_bounds(
        "DemoFace_10K",
        &demo,
        &[
            (Pronasal, 0.7),
            (CheilionRight, 11.5),
            (CheilionLeft, 10.5),
            (EndocanthionRight, 24.4),
            (EndocanthionLeft, 23.2),
        ],
    );
}
