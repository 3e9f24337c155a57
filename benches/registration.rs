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
    ms: [f64; 3],
}

impl Acc {
    fn new() -> Self {
        Acc {
            tps: vec![],
            mean: vec![],
            p95: vec![],
            ms: [0.0; 3],
        }
    }
    fn print(&self, name: &str) {
        let n = self.mean.len() as f64;
        let avg = |v: &[f64]| v.iter().sum::<f64>() / n;
        println!(
            "{name:<8} faces {:>3}  error after TPS {:.2} mm  final mean {:.2} mm  p95 {:.2} mm  | ms/face: tps {:.1} refit {:.1} icp {:.1}",
            self.mean.len(),
            avg(&self.tps),
            avg(&self.mean),
            avg(&self.p95),
            self.ms[0] / n,
            self.ms[1] / n,
            self.ms[2] / n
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
    let idx = SurfaceIndex::new(&m).unwrap();
    let r = register(reference, &idx, lm, p).unwrap();
    let cov = measure::covered(&face.positions, &idx, 2.0);
    if let Some(dir) = &dump.dir {
        let names = reference.landmarks.shared_names(lm);
        let src: Vec<[f64; 3]> = names
            .iter()
            .filter_map(|n| reference.landmarks.get(*n))
            .collect();
        let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| lm.get(*n)).collect();
        let t = facecorpus::register::tps::umeyama(&src, &dst, None).unwrap();
        let aligned: Vec<[f64; 3]> = reference
            .mesh
            .positions
            .iter()
            .map(|q| facecorpus::register::tps::apply_linear(&t, *q))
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
        io::write_mesh(&dir.join(format!("{n}.scan.off")), &m).unwrap();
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
    acc.tps.push(e0.mean);
    acc.mean.push(e.mean);
    acc.p95.push(e.p95);
    for k in 0..3 {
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
    for (i, a) in args.iter().enumerate() {
        if a == "--set" {
            let kv = &args[i + 1];
            let (k, v) = kv.split_once('=').unwrap();
            let (t, key) = k.split_once('.').unwrap();
            let val: toml::Value =
                toml::from_str::<toml::Table>(&format!("x = {v}")).unwrap()["x"].clone();
            table[t].as_table_mut().unwrap().insert(key.into(), val);
        }
    }
    let p: RegisterParams = toml::Value::Table(table).try_into().unwrap();
    p.validate().unwrap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .unwrap();
    println!("preset {preset} with overrides: {p:?}");

    let d = samples().join("meshmonk");
    let template = load(&d.join("Template.obj"));
    let lm = pipeline::read_landmarks(&d.join("Template.landmarks.json"), &yup()).unwrap();
    let reference = Reference::new(template.clone(), lm.clone(), p.refit.samples).unwrap();
    let mut acc = Acc::new();
    let t = Instant::now();
    for k in 1..=faces.min(45) {
        let face = load(&d.join(format!("simulated/SIMPOP_{k:02}.obj")));
        let flm = facecorpus::landmarks::transfer(&lm, &template, &face).unwrap();
        case(
            &reference,
            &face,
            &flm,
            &p,
            &mut acc,
            &dump(format!("simpop_{k:02}")),
        );
    }
    acc.print("SIMPOP");
    eprintln!("  ({:.1} s)", t.elapsed().as_secs_f64());

    let model = SurreyModel::load(&samples().join("sfm")).unwrap();
    let rm = model.mean_face();
    let reference = Reference::new(rm.clone(), model.landmarks(&rm), p.refit.samples).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut acc = Acc::new();
    for sample in 0..faces {
        let face = model.random_face(&mut rng);
        let lm = model.landmarks(&face);
        case(
            &reference,
            &face,
            &lm,
            &p,
            &mut acc,
            &dump(format!("sfm_{sample:02}")),
        );
    }
    acc.print("SFM");
}
