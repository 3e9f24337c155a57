//! Registration accuracy and speed on real faces with known correspondence.
//!
//! `cargo bench --bench registration -- [--faces N] [--preset thesis|default]
//! [--set icp.alpha=0.3 ...] [--threads N]` re-scans SIMPOP faces (MeshMonk
//! template topology) and Surrey Face Model samples with the virtual
//! scanner (30,000 vertices), registers the reference with the chosen
//! parameters and prints the per-vertex correspondence error over covered
//! vertices (mean and p95, mm) and the time per stage. Numbers are printed,
//! never asserted. `--dump DIR` also writes every case for the MeshMonk
//! peer, `scripts/peer_meshmonk.py DIR`.
//!
//! More choices:
//! - `--sets simpop,sfm`: which sets (default both);
//! - `--simpop-first K`: the first SIMPOP face (default 1; faces K to
//!   K + N - 1, at most 45);
//! - `--sfm-seed S`: the seed of the Surrey faces (default 11);
//! - `--simpop-model M`, `--sfm-model M`: a shape model (a corpus built on
//!   that reference, its `model/` or its `.npz`) that guides the
//!   registration (`[register.prior]`, set with `--set prior.noise_mm=2`);
//! - `--stress pinhole,pose,...`: the Surrey set is the stress benchmark's
//!   faces of these variations instead (`[input.stress]` seed 15: other
//!   identities, other scanners and poses, `docs/landmarks-stress.md`),
//!   despiked and smoothed as the build prepares a scan;
//! - `--truth-model`: instead of the corpus's model, a model over the same
//!   vertices fitted to the true shapes of its train faces (the corpus's
//!   `sfm/<face>.truth.off`): what the prior does with a model free of
//!   registration error, an upper bound;
//! - `--five`: only the five landmarks MeshMonk takes (inner eye corners,
//!   nose tip, mouth corners) guide the registration;
//! - `--groupwise R --train N [--sets simpop]`: the test faces measured,
//!   then `R` rounds of: register `N` train faces with the current model
//!   (none in round 0), fit a model of their face regions (rigid, at most
//!   200 components), measure the test faces with it. Surrey: train faces
//!   seed 101, test faces seed 11; SIMPOP: train faces 1 to `N`, test faces
//!   the next ones.

mod common;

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
use std::path::{Path, PathBuf};
use std::time::Instant;

fn samples() -> PathBuf {
    std::env::var_os("FACECORPUS_SAMPLES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

fn yup() -> FrameTransform {
    FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap()
}

fn load(path: &Path) -> Mesh {
    let mut m = io::read_mesh(path, None, &io::ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e} (set FACECORPUS_SAMPLES)"));
    let f = yup();
    for p in &mut m.positions {
        *p = f.apply(*p);
    }
    m
}

struct Acc {
    tps: Vec<f64>,
    mean: Vec<f64>,
    p95: Vec<f64>,
    /// Final mean error over the covered face-region vertices.
    face: Vec<f64>,
    /// Mean error after each phase ("tps", "refit", "prior", "icp 5").
    phases: std::collections::BTreeMap<String, Vec<f64>>,
    ms: [f64; 4],
}

impl Acc {
    fn new() -> Self {
        Acc {
            tps: vec![],
            mean: vec![],
            p95: vec![],
            face: vec![],
            phases: Default::default(),
            ms: [0.0; 4],
        }
    }
    fn print(&self, name: &str) {
        let n = self.mean.len() as f64;
        let avg = |v: &[f64]| v.iter().sum::<f64>() / n;
        println!(
            "{name:<8} faces {:>3}  error after TPS {:.2} mm  final mean {:.2} mm  p95 {:.2} mm  | ms/face: tps {:.1} refit {:.1} prior {:.1} icp {:.1}",
            self.mean.len(),
            avg(&self.tps),
            avg(&self.mean),
            avg(&self.p95),
            self.ms[0] / n,
            self.ms[1] / n,
            self.ms[2] / n,
            self.ms[3] / n
        );
        let phases: Vec<String> = ["tps", "refit", "prior"]
            .iter()
            .filter_map(|k| self.phases.get(*k).map(|v| format!("{k} {:.2}", avg(v))))
            .collect();
        println!(
            "         face regions only: final mean {:.2} mm; after {}",
            avg(&self.face),
            phases.join(", ")
        );
    }
}

/// Where `--dump DIR` writes each case for the MeshMonk peer
/// (`scripts/peer_meshmonk.py`): the scan, the truth, the coverage mask and
/// the reference after a similarity fit on the landmarks.
struct Dump {
    dir: Option<PathBuf>,
    name: String,
}

fn case(
    reference: &Reference,
    face: &Mesh,
    lm: &Landmarks,
    p: &RegisterParams,
    acc: &mut Acc,
    dump: &Dump,
) {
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
    measure_case(reference, &m, face, lm, p, acc, dump);
}

/// `lm`, or with `--five` among the arguments only the five landmarks
/// MeshMonk takes (inner eye corners, nose tip, mouth corners).
fn given(lm: &Landmarks) -> Landmarks {
    use facecorpus::landmarks::LandmarkName as L;
    let mut lm = lm.clone();
    if std::env::args().any(|a| a == "--five") {
        let keep = [
            L::EndocanthionRight,
            L::EndocanthionLeft,
            L::Pronasal,
            L::CheilionRight,
            L::CheilionLeft,
        ];
        lm.0.retain(|n, _| keep.contains(n));
    }
    lm
}

/// Registers `reference` onto the prepared scan `m` with the [`given`]
/// landmarks and measures against `face` (the truth in the reference's
/// topology).
fn measure_case(
    reference: &Reference,
    m: &Mesh,
    face: &Mesh,
    lm: &Landmarks,
    p: &RegisterParams,
    acc: &mut Acc,
    dump: &Dump,
) {
    let lm = &given(lm);
    let idx = SurfaceIndex::new(m).unwrap();
    let r = register(reference, &idx, lm, p).unwrap();
    let cov = measure::covered(&face.positions, &idx, 2.0);
    if let Some(dir) = &dump.dir {
        let names = reference.landmarks.shared_names(lm);
        let src: Vec<[f64; 3]> = names
            .iter()
            .filter_map(|n| reference.landmarks.get(*n))
            .collect();
        let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| lm.get(*n)).collect();
        let t = facecorpus::geometry::tps::umeyama(&src, &dst, None).unwrap();
        let aligned: Vec<[f64; 3]> = reference
            .mesh
            .positions
            .iter()
            .map(|q| facecorpus::geometry::tps::apply_linear(&t, *q))
            .collect();
        let n = &dump.name;
        let set = n.split('_').next().unwrap_or("case");
        io::write_mesh(&dir.join(format!("{set}.reference.off")), &reference.mesh).unwrap();
        facecorpus::io::landmarks::write(
            &dir.join(format!("{set}.reference.landmarks.json")),
            facecorpus::frame::Units::Mm,
            &reference.landmarks,
        )
        .unwrap();
        io::write_mesh(&dir.join(format!("{n}.scan.off")), m).unwrap();
        io::write_mesh(&dir.join(format!("{n}.truth.off")), face).unwrap();
        io::write_mesh(
            &dir.join(format!("{n}.floating.off")),
            &Mesh::new(aligned, reference.mesh.triangles.clone()),
        )
        .unwrap();
        facecorpus::io::landmarks::write(
            &dir.join(format!("{n}.landmarks.json")),
            facecorpus::frame::Units::Mm,
            lm,
        )
        .unwrap();
        let mask: String = cov.iter().map(|c| if *c { "1\n" } else { "0\n" }).collect();
        std::fs::write(dir.join(format!("{n}.covered.txt")), mask).unwrap();
    }
    let e0 = Stats::of(&measure::correspondence_errors(
        &r.snapshots[0],
        &face.positions,
        &cov,
    ));
    let e = Stats::of(&measure::correspondence_errors(
        r.positions(),
        &face.positions,
        &cov,
    ));
    let regions =
        facecorpus::corpus::regions::label(&reference.mesh.positions, &reference.landmarks)
            .unwrap();
    let other = facecorpus::corpus::regions::index("other").unwrap() as u8;
    let face_cov: Vec<bool> = cov
        .iter()
        .zip(&regions)
        .map(|(c, l)| *c && *l != other)
        .collect();
    acc.face.push(
        Stats::of(&measure::correspondence_errors(
            r.positions(),
            &face.positions,
            &face_cov,
        ))
        .mean,
    );
    for ((phase, it), snap) in r.phases().iter().zip(&r.snapshots) {
        if *it == 0 {
            acc.phases.entry(phase.to_string()).or_default().push(
                Stats::of(&measure::correspondence_errors(
                    snap,
                    &face.positions,
                    &face_cov,
                ))
                .mean,
            );
        }
    }
    acc.tps.push(e0.mean);
    acc.mean.push(e.mean);
    acc.p95.push(e.p95);
    for k in 0..4 {
        acc.ms[k] += r.ms[k];
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| common::arg(&args, k);
    let faces: usize = get("--faces").map_or(10, |v| v.parse().unwrap());
    let threads: usize = get("--threads").map_or(1, |v| v.parse().unwrap());
    let preset = get("--preset").unwrap_or_else(|| "default".into());
    let dump_dir = get("--dump").map(PathBuf::from);
    if let Some(d) = &dump_dir {
        std::fs::create_dir_all(d).unwrap();
    }
    let dump = |name: String| Dump {
        dir: dump_dir.clone(),
        name,
    };
    let mut table =
        toml::Table::try_from(RegisterParams::preset(&preset).expect("preset")).unwrap();
    for (k, val) in common::sets(&args) {
        let (t, key) = k
            .split_once('.')
            .unwrap_or_else(|| panic!("--set {k}: name the table, e.g. icp.alpha"));
        // (`prior` is left out of the serialised defaults.)
        table
            .entry(t)
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .unwrap()
            .insert(key.into(), val);
    }
    let p: RegisterParams = toml::Value::Table(table).try_into().unwrap();
    p.validate().unwrap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .unwrap();
    println!("preset {preset} with overrides: {p:?}");

    let sets = get("--sets").unwrap_or_else(|| "simpop,sfm".into());
    let with_prior = |r: Reference, key: &str| match get(key) {
        None => r,
        Some(m) => {
            let mut file = facecorpus::shape_model::file::read(Path::new(&m)).unwrap();
            if args.iter().any(|a| a == "--truth-model") {
                file.model = truth_model(Path::new(&m), &file);
            }
            let prior = facecorpus::register::prior::ModelPrior::new(
                file,
                &r.mesh,
                &r.landmarks,
                p.prior.components,
            )
            .unwrap();
            println!(
                "{key}: {} components over {} vertices",
                prior.n_components(),
                prior.n_vertices()
            );
            r.with_prior(prior)
        }
    };
    if let Some(rounds) = get("--groupwise") {
        let train: usize = get("--train").map_or(40, |v| v.parse().unwrap());
        let set = if sets == "simpop" { "simpop" } else { "sfm" };
        groupwise(&p, set, faces, train, rounds.parse().unwrap());
        return;
    }
    if sets.contains("simpop") {
        simpop(&p, faces, &get, &with_prior, &dump);
    }
    if sets.contains("sfm") {
        sfm(&p, faces, &get, &with_prior, &dump);
    }
}

fn simpop(
    p: &RegisterParams,
    faces: usize,
    get: &dyn Fn(&str) -> Option<String>,
    with_prior: &dyn Fn(Reference, &str) -> Reference,
    dump: &dyn Fn(String) -> Dump,
) {
    let first: usize = get("--simpop-first").map_or(1, |v| v.parse().unwrap());
    let d = samples().join("meshmonk");
    let template = load(&d.join("Template.obj"));
    let lm = pipeline::read_landmarks(&d.join("Template.landmarks.json"), &yup()).unwrap();
    let reference = with_prior(
        Reference::new(template.clone(), lm.clone(), p.refit.samples).unwrap(),
        "--simpop-model",
    );
    let mut acc = Acc::new();
    let t = Instant::now();
    for k in first..(first + faces).min(46) {
        let face = load(&d.join(format!("simulated/SIMPOP_{k:02}.obj")));
        let flm = facecorpus::landmarks::transfer(&lm, &template, &face).unwrap();
        case(
            &reference,
            &face,
            &flm,
            p,
            &mut acc,
            &dump(format!("simpop_{k:02}")),
        );
    }
    acc.print("SIMPOP");
    eprintln!("  ({:.1} s)", t.elapsed().as_secs_f64());
}

fn sfm(
    p: &RegisterParams,
    faces: usize,
    get: &dyn Fn(&str) -> Option<String>,
    with_prior: &dyn Fn(Reference, &str) -> Reference,
    dump: &dyn Fn(String) -> Dump,
) {
    let model = SurreyModel::load(&samples().join("sfm")).unwrap();
    let rm = model.mean_face();
    let reference = with_prior(
        Reference::new(rm.clone(), model.landmarks(&rm), p.refit.samples).unwrap(),
        "--sfm-model",
    );
    if let Some(list) = get("--stress") {
        use facecorpus::synth::stress::{self, StressOptions, StressSource, Variation};
        let opts = StressOptions {
            source: StressSource::Sfm,
            model: samples().join("sfm"),
            faces,
            ..Default::default()
        };
        for v in list.split(',') {
            let variation = Variation::parse(v).unwrap_or_else(|| panic!("no variation {v}"));
            let mut acc = Acc::new();
            for k in 0..faces {
                let f = stress::stress_face(&opts, variation, k).unwrap();
                let prepared = pipeline::prepare_mesh(
                    f.scan,
                    Default::default(),
                    &Default::default(),
                    Path::new(v),
                )
                .unwrap();
                let prepared = pipeline::despike_stage(prepared, &Default::default());
                let prepared = pipeline::smooth_stage(prepared, &Default::default());
                measure_case(
                    &reference,
                    &prepared.mesh,
                    &f.truth,
                    &f.landmarks,
                    p,
                    &mut acc,
                    &dump(format!("stress-{}_{k:02}", v.replace('_', "-"))),
                );
            }
            acc.print(&format!("SFM {v}"));
        }
        return;
    }
    let seed: u64 = get("--sfm-seed").map_or(11, |v| v.parse().unwrap());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut acc = Acc::new();
    for sample in 0..faces {
        let face = model.random_face(&mut rng);
        let lm = model.landmarks(&face);
        case(
            &reference,
            &face,
            &lm,
            p,
            &mut acc,
            &dump(format!("sfm_{sample:02}")),
        );
    }
    acc.print("SFM");
}

/// The model of the true shapes of the train faces of the corpus at `dir`,
/// over the vertices of its model `file`.
fn truth_model(
    dir: &Path,
    file: &facecorpus::shape_model::file::ModelFile,
) -> facecorpus::shape_model::ShapeModel {
    let corpus = facecorpus::release::read::Corpus::read(dir).unwrap();
    let read = |p: PathBuf| io::read_mesh(&p, None, &io::ReadOptions::default()).unwrap();
    let at = |m: &Mesh| -> Vec<[f64; 3]> {
        file.vertices
            .iter()
            .map(|&v| m.positions[v as usize])
            .collect()
    };
    let shapes: Vec<Vec<[f64; 3]>> = corpus
        .ok_faces()
        .filter(|f| f.split == "train")
        .map(|f| at(&read(dir.join(format!("sfm/{}.truth.off", f.face)))))
        .collect();
    let anchor = at(&read(dir.join("reference.off")));
    let k = file.model.n_components();
    facecorpus::shape_model::fit(&shapes, &anchor, file.model.alignment, k)
        .unwrap()
        .model
}

/// `--groupwise`: on the Surrey set, the Surrey mean registered onto
/// `train` re-scanned Surrey faces (seed 101) and the `faces` test faces
/// (seed 11); on the SIMPOP set, the template onto SIMPOP faces 1 to
/// `train` and the test faces after them.
fn groupwise(p: &RegisterParams, set: &str, faces: usize, train: usize, rounds: usize) {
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
    if set == "simpop" {
        let d = samples().join("meshmonk");
        let template = load(&d.join("Template.obj"));
        let lm = pipeline::read_landmarks(&d.join("Template.landmarks.json"), &yup()).unwrap();
        let case = |k: usize| {
            let face = load(&d.join(format!("simulated/SIMPOP_{k:02}.obj")));
            let flm = facecorpus::landmarks::transfer(&lm, &template, &face).unwrap();
            (rescan(&face), face, flm)
        };
        let train_set: Vec<_> = (1..=train.min(44)).map(case).collect();
        let test_set: Vec<_> = (train.min(44) + 1..=(train + faces).min(45))
            .map(case)
            .collect();
        rounds_of(p, &template, &lm, &train_set, &test_set, rounds);
    } else {
        let sfm = SurreyModel::load(&samples().join("sfm")).unwrap();
        let rm = sfm.mean_face();
        let set = |seed: u64, n: usize| -> Vec<(Mesh, Mesh, Landmarks)> {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            (0..n)
                .map(|_| {
                    let face = sfm.random_face(&mut rng);
                    let lm = sfm.landmarks(&face);
                    (rescan(&face), face, lm)
                })
                .collect()
        };
        let (train_set, test_set) = (set(101, train), set(11, faces));
        rounds_of(p, &rm, &sfm.landmarks(&rm), &train_set, &test_set, rounds);
    }
}

/// Measures `test` with the current model (none at first), then registers
/// `train`, models their face regions and takes that model, `rounds` times.
fn rounds_of(
    p: &RegisterParams,
    rm: &Mesh,
    rlm: &Landmarks,
    train: &[(Mesh, Mesh, Landmarks)],
    test: &[(Mesh, Mesh, Landmarks)],
    rounds: usize,
) {
    use facecorpus::register::prior::ModelPrior;
    use facecorpus::shape_model::file::ModelFile;
    let base = || Reference::new(rm.clone(), rlm.clone(), p.refit.samples).unwrap();
    use facecorpus::corpus::shape::{model_triangles, model_vertices};
    let regions = facecorpus::corpus::regions::label(&rm.positions, rlm).unwrap();
    let vertices = model_vertices(&Default::default(), Some(&regions), rm.n_vertices());
    let triangles = model_triangles(rm, &vertices);
    let mut reference = base();
    for round in 0..=rounds {
        let mut acc = Acc::new();
        for (m, face, lm) in test {
            let no_dump = Dump {
                dir: None,
                name: String::new(),
            };
            measure_case(&reference, m, face, lm, p, &mut acc, &no_dump);
        }
        acc.print(&format!(
            "round {round} ({} train, {} test)",
            train.len(),
            test.len()
        ));
        if round == rounds {
            break;
        }
        let mut train_acc = Acc::new();
        let shapes: Vec<Vec<[f64; 3]>> = train
            .iter()
            .map(|(m, face, lm)| {
                let idx = SurfaceIndex::new(m).unwrap();
                let r = register(&reference, &idx, &given(lm), p).unwrap();
                let cov = measure::covered(&face.positions, &idx, 2.0);
                train_acc.mean.push(
                    Stats::of(&measure::correspondence_errors(
                        r.positions(),
                        &face.positions,
                        &cov,
                    ))
                    .mean,
                );
                vertices
                    .iter()
                    .map(|&v| r.positions()[v as usize])
                    .collect()
            })
            .collect();
        println!(
            "         train faces registered with this model: mean error {:.2} mm",
            train_acc.mean.iter().sum::<f64>() / train_acc.mean.len() as f64
        );
        let anchor: Vec<[f64; 3]> = vertices.iter().map(|&v| rm.positions[v as usize]).collect();
        let model = facecorpus::shape_model::fit(
            &shapes,
            &anchor,
            facecorpus::geometry::tps::Alignment::Rigid,
            200,
        )
        .unwrap()
        .model;
        let file = ModelFile {
            path: PathBuf::from(format!("groupwise round {}", round + 1)),
            model,
            vertices: vertices.clone(),
            triangles: triangles.clone(),
        };
        let prior = ModelPrior::new(file, rm, rlm, p.prior.components).unwrap();
        reference = base().with_prior(prior);
    }
}
