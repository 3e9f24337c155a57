//! Accuracy and speed of the expert landmark rules (thesis tables 3.1, 3.2).
//!
//! `cargo bench --bench landmarks -- [--faces N] [--vertices V]
//! [--eigenpairs E] [--set key=value ...] [--verbose] [--surrey-only]` runs, on N synthetic faces (V
//! scan vertices, default 65,000) and N Surrey Face Model samples re-scanned
//! at 30,000 vertices, the pipeline's preprocessing (Taubin smoothing, spike
//! removal, features with E eigenpairs, default 100) and
//! [`expert_landmarks`], and prints per landmark the error against ground
//! truth (mean, standard deviation, min, max in mm, % within 10 and 20
//! mm), the time of `expert_landmarks` per face, and the nose tip on the
//! synthetic faces turned by a random rotation (yaw, pitch and roll each
//! uniform in ±45°) by the closest-to-camera and the rotation-invariant
//! rules, and on the real scans menpo3d `james.obj` and MeshMonk
//! `DemoFace_10K.obj` (each ground-truth landmark's error). `--surrey-only` skips the synthetic faces. `--set` overrides a field of `[landmarks.expert]`, e.g.
//! `--set chin_below=0.15`. Numbers are printed, never asserted; the
//! computation is deterministic.

mod common;

use facecorpus::frame::FrameTransform;
use facecorpus::geometry::features::{compute_features, FeatureParams, VertexFeatures};
use facecorpus::geometry::normalise::unit_height_scale;
use facecorpus::landmarks::expert::{expert_landmarks, sanity, ExpertParams, NoseTipRule};
use facecorpus::landmarks::{LandmarkName, Landmarks};
use facecorpus::mesh::Mesh;
use facecorpus::synth::scanner::{scan, ScanOptions};
use facecorpus::synth::sfm::SurreyModel;
use facecorpus::synth::{generate_face, SynthOptions};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn samples() -> PathBuf {
    std::env::var_os("FACECORPUS_SAMPLES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

fn preprocess(mut m: Mesh, eigenpairs: usize) -> (Mesh, VertexFeatures) {
    facecorpus::geometry::smooth::taubin(&mut m, &Default::default());
    facecorpus::geometry::spikes::despike(&mut m, &Default::default());
    let mut fp = FeatureParams::default();
    fp.hks.eigenpairs = eigenpairs;
    let f = compute_features(&m, &fp).expect("features");
    (m, f)
}

#[derive(Default)]
struct Table {
    verbose: bool,
    errors: BTreeMap<LandmarkName, Vec<f64>>,
    missing: BTreeMap<LandmarkName, usize>,
    ms: Vec<f64>,
    insane: usize,
}

impl Table {
    fn add(&mut self, found: &Landmarks, truth: &Landmarks, missing: &[(LandmarkName, String)]) {
        for n in &LandmarkName::ALL[..10] {
            if let (Some(a), Some(b)) = (found.get(*n), truth.get(*n)) {
                if self.verbose {
                    let d = facecorpus::mesh::sub(a, b);
                    eprintln!(
                        "  {:<16} found - truth = ({:+6.1}, {:+6.1}, {:+6.1}) mm; truth ({:.1}, {:.1}, {:.1})",
                        n.as_str(), d[0], d[1], d[2], b[0], b[1], b[2]
                    );
                }
                self.errors
                    .entry(*n)
                    .or_default()
                    .push(facecorpus::mesh::dist(a, b));
            }
        }
        for (n, why) in missing {
            if self.verbose {
                eprintln!("  {:<16} missing: {why}", n.as_str());
            }
            *self.missing.entry(*n).or_default() += 1;
        }
        if !sanity(found).is_empty() {
            self.insane += 1;
        }
    }

    fn print(&self, title: &str) {
        println!("\n{title}");
        println!(
            "{:<16} {:>4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8}",
            "landmark", "n", "mean", "std", "min", "max", "<=10mm", "<=20mm", "missing"
        );
        for n in &LandmarkName::ALL[..10] {
            let miss = self.missing.get(n).copied().unwrap_or(0);
            match self.errors.get(n) {
                Some(e) if !e.is_empty() => {
                    let k = e.len() as f64;
                    let mean = e.iter().sum::<f64>() / k;
                    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / k).sqrt();
                    let min = e.iter().copied().fold(f64::INFINITY, f64::min);
                    let max = e.iter().copied().fold(0.0, f64::max);
                    let within = |d: f64| 100.0 * e.iter().filter(|&&x| x <= d).count() as f64 / k;
                    println!(
                        "{:<16} {:>4} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>6.1}% {:>6.1}% {:>8}",
                        n.as_str(),
                        e.len(),
                        mean,
                        sd,
                        min,
                        max,
                        within(10.0),
                        within(20.0),
                        miss
                    );
                }
                _ => println!(
                    "{:<16} {:>4} {:>57} {:>8}",
                    n.as_str(),
                    0,
                    "(no ground truth or not found)",
                    miss
                ),
            }
        }
        if !self.ms.is_empty() {
            let k = self.ms.len() as f64;
            let mean = self.ms.iter().sum::<f64>() / k;
            let max = self.ms.iter().copied().fold(0.0, f64::max);
            println!(
                "expert_landmarks: {mean:.1} ms/face mean, {max:.1} ms max; sets failing sanity(): {}",
                self.insane
            );
        }
    }
}

fn rotation(rng: &mut impl Rng, max_deg: f64) -> [[f64; 3]; 3] {
    let mut a = [0.0; 3];
    for x in &mut a {
        *x = rng.random_range(-max_deg..max_deg).to_radians();
    }
    let (sx, cx) = a[0].sin_cos();
    let (sy, cy) = a[1].sin_cos();
    let (sz, cz) = a[2].sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    mul(rz, mul(ry, rx))
}

fn mul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn apply(r: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| facecorpus::mesh::dot(r[i], p))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| common::arg(&args, k);
    let faces: usize = get("--faces").map_or(10, |v| v.parse().expect("--faces N"));
    let vertices: usize = get("--vertices").map_or(65_000, |v| v.parse().expect("--vertices V"));
    let eig: usize = get("--eigenpairs").map_or(100, |v| v.parse().expect("--eigenpairs E"));
    let mut table = toml::Table::try_from(ExpertParams::default()).expect("params");
    for (k, val) in common::sets(&args) {
        table.insert(k, val);
    }
    let params: ExpertParams = table.try_into().expect("[landmarks.expert] parameters");
    println!("{faces} synthetic faces at {vertices} vertices, {faces} SFM re-scans at 30000, {eig} eigenpairs");

    let opts = SynthOptions {
        scan_vertices: vertices,
        ..Default::default()
    };
    let verbose = args.iter().any(|a| a == "--verbose");
    let mut synth = Table {
        verbose,
        ..Default::default()
    };
    let mut closest = Table::default();
    let mut invariant = Table::default();
    let mut colourless = Table {
        verbose,
        ..Default::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(32);
    let synthetic = if args.iter().any(|a| a == "--surrey-only") {
        0
    } else {
        faces
    };
    for k in 0..synthetic {
        let face = generate_face(k, &opts).expect("synthetic face");
        let (m, f) = preprocess(face.scan, eig);
        let h = unit_height_scale(&m).expect("height");
        let t0 = Instant::now();
        let r = expert_landmarks(&m, &f, h, &params).expect("expert landmarks");
        synth.ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if verbose {
            eprintln!("synthetic face {k}: mouth {:?}", r.mouth);
        }
        synth.add(&r.landmarks, &face.landmarks, &r.missing);
        // Without colour: the geometric mouth rule.
        let mut fg = f.clone();
        fg.hsv = None;
        let rg = expert_landmarks(&m, &fg, h, &params).expect("expert landmarks");
        colourless.add(&rg.landmarks, &face.landmarks, &rg.missing);
        // Rotated: both nose tip rules.
        let rot = rotation(&mut rng, 45.0);
        let mut mr = m.clone();
        for p in &mut mr.positions {
            *p = apply(&rot, *p);
        }
        let mut fr = f.clone();
        for v in fr
            .normals
            .iter_mut()
            .chain(&mut fr.dir1)
            .chain(&mut fr.dir2)
        {
            *v = apply(&rot, *v);
        }
        let truth = face.landmarks.map(|p| apply(&rot, p));
        let hr = unit_height_scale(&mr).expect("height");
        for (rule, t) in [
            (NoseTipRule::Closest, &mut closest),
            (NoseTipRule::RotationInvariant, &mut invariant),
        ] {
            let pr = ExpertParams {
                nose_tip: rule,
                ..params
            };
            let r = expert_landmarks(&mr, &fr, hr, &pr).expect("expert landmarks");
            let mut only = Landmarks::new();
            if let Some(p) = r.landmarks.get(LandmarkName::Pronasal) {
                only.insert(LandmarkName::Pronasal, p);
            }
            t.add(&only, &truth, &[]);
        }
        eprint!(".");
    }
    synth.print(&format!(
        "synthetic faces ({vertices} vertices), colour rule"
    ));
    colourless.print("synthetic faces without colour (geometric mouth rule)");
    closest.print("nose tip on randomly rotated synthetic faces: closest to camera");
    invariant.print("nose tip on randomly rotated synthetic faces: rotation invariant");

    surrey_faces(faces, eig, &params, verbose);
    real_scans(eig, &params);
}

/// The expert rules on `faces` Surrey Face Model re-scans of 30,000
/// vertices (no colour, no neck).
fn surrey_faces(faces: usize, eig: usize, params: &ExpertParams, verbose: bool) {
    let model = SurreyModel::load(&samples().join("sfm"))
        .unwrap_or_else(|e| panic!("{e} (set FACECORPUS_SAMPLES)"));
    let mut sfm = Table {
        verbose,
        ..Default::default()
    };
    for s in 0..faces as u64 {
        let face = model.random_face(&mut rand_chacha::ChaCha8Rng::seed_from_u64(s));
        let truth = model.landmarks(&face);
        let sc = scan(
            &face,
            &ScanOptions {
                target_vertices: 30_000,
                seed: 7,
                ..Default::default()
            },
        )
        .expect("scan");
        let (m, f) = preprocess(sc.mesh, eig);
        let h = unit_height_scale(&m).expect("height");
        let t0 = Instant::now();
        let r = expert_landmarks(&m, &f, h, params).expect("expert landmarks");
        sfm.ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if verbose {
            let (lo, _) = m.bounds().expect("bounds");
            eprintln!(
                "SFM face {s}: mouth {:?}, mm_per_unit {h:.1}, lowest z {:.1}",
                r.mouth, lo[2]
            );
        }
        sfm.add(&r.landmarks, &truth, &r.missing);
        eprint!(".");
    }
    eprintln!();
    sfm.print("Surrey Face Model re-scans (30000 vertices, no colour, no neck)");
}

/// The expert rules on the real scans james and DemoFace_10K (+y up, +z
/// front), landmark by landmark.
fn real_scans(eig: usize, params: &ExpertParams) {
    let f = FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap();
    for (mesh, lms) in [
        ("menpo3d/james.obj", "menpo3d/james.landmarks.json"),
        (
            "meshmonk/DemoFace_10K.obj",
            "meshmonk/DemoFace.landmarks.json",
        ),
    ] {
        let mut m = facecorpus::io::read_mesh(&samples().join(mesh), None, &Default::default())
            .unwrap_or_else(|e| panic!("{e} (set FACECORPUS_SAMPLES)"));
        for p in &mut m.positions {
            *p = f.apply(*p);
        }
        let truth = facecorpus::io::landmarks::read(&samples().join(lms))
            .unwrap_or_else(|e| panic!("{e}"))
            .landmarks
            .map(|p| f.apply(p));
        let nv = m.n_vertices();
        let colour = m.colors.is_some();
        let (m, feat) = preprocess(m, eig);
        let h = unit_height_scale(&m).expect("height");
        let t0 = Instant::now();
        let r = expert_landmarks(&m, &feat, h, params).expect("expert landmarks");
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        println!(
            "\n{mesh} ({nv} vertices, colour {colour}, mouth {:?}): {ms:.1} ms, sanity {:?}",
            r.mouth,
            sanity(&r.landmarks)
        );
        for n in &LandmarkName::ALL[..10] {
            if let Some(b) = truth.get(*n) {
                match r.landmarks.get(*n) {
                    Some(a) => {
                        let d = facecorpus::mesh::sub(a, b);
                        println!(
                            "  {:<16} {:6.2} mm  found - truth = ({:+6.1}, {:+6.1}, {:+6.1})",
                            n.as_str(),
                            facecorpus::mesh::dist(a, b),
                            d[0],
                            d[1],
                            d[2]
                        );
                    }
                    None => println!("  {:<16} missing", n.as_str()),
                }
            }
        }
    }
}
