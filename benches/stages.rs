//! Per-stage wall time on a BJUT-size synthetic scan, one thread.
//!
//! `cargo bench --bench stages -- [--repeat N] [--threads N]` generates a
//! 65,000-vertex synthetic scan (written as BJUT text) and a 30,000-vertex
//! reference, then times each stage of the pipeline on them: ingest (read
//! and frame conversion), clean, smooth, the landmark TPS, the refit, the
//! ICP and the measurement, for both presets. It prints the median over
//! the repeats and the process's peak resident memory. Nothing is asserted.

mod common;

use facecorpus::geometry::{smooth, spatial::SurfaceIndex};
use facecorpus::io;
use facecorpus::measure;
use facecorpus::mesh::clean;
use facecorpus::register::{register, Reference, RegisterParams};
use facecorpus::stats::Stats;
use facecorpus::synth::{self, SynthOptions};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| common::arg(&args, k);
    let repeat: usize = get("--repeat").map_or(5, |v| v.parse().unwrap());
    let threads: usize = get("--threads").map_or(1, |v| v.parse().unwrap());
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .unwrap();
    let opts = SynthOptions {
        faces: 1,
        ..Default::default()
    };
    let face = synth::generate_face(0, &opts).unwrap();
    let (ref_mesh, ref_lm) = synth::reference(&opts);
    let dir = std::env::temp_dir().join(format!("facecorpus-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("face.txt");
    io::write_mesh(&path, &face.scan).unwrap();
    println!(
        "scan: {} vertices, {} triangles ({:.1} MB BJUT text); reference: {} vertices; {threads} thread(s), median of {repeat}",
        face.scan.n_vertices(),
        face.scan.n_triangles(),
        std::fs::metadata(&path).unwrap().len() as f64 / 1e6,
        ref_mesh.n_vertices()
    );
    let (mut t_in, mut t_cl, mut t_sm, mut t_ix) = (vec![], vec![], vec![], vec![]);
    let mut prepared = None;
    for _ in 0..repeat {
        let t = Instant::now();
        let m = io::read_mesh(&path, None, &Default::default()).unwrap();
        t_in.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let c = clean::clean(&m, clean::KeepComponents::Largest);
        t_cl.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let mut s = c.mesh;
        smooth::taubin(&mut s, &Default::default());
        t_sm.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let idx = SurfaceIndex::new(&s).unwrap();
        t_ix.push(t.elapsed().as_secs_f64() * 1e3);
        prepared = Some((s, idx));
    }
    let (ti, tc, ts, tx) = (
        common::median(t_in),
        common::median(t_cl),
        common::median(t_sm),
        common::median(t_ix),
    );
    println!("ingest {ti:.1} ms, clean {tc:.1} ms, smooth {ts:.1} ms (sum {:.1} ms); surface index {tx:.1} ms", ti + tc + ts);
    let (_, idx) = prepared.unwrap();
    for (name, p) in [
        ("thesis", RegisterParams::thesis()),
        ("default", RegisterParams::default()),
    ] {
        let reference = Reference::new(ref_mesh.clone(), ref_lm.clone(), p.refit.samples).unwrap();
        let (mut a, mut b, mut c, mut m) = (vec![], vec![], vec![], vec![]);
        let mut err = 0.0;
        for _ in 0..repeat {
            let r = register(&reference, &idx, &face.landmarks, &p).unwrap();
            a.push(r.ms[0]);
            b.push(r.ms[1]);
            c.push(r.ms[3]);
            let t = Instant::now();
            let cov = measure::covered(&face.truth.positions, &idx, 2.0);
            for s in &r.snapshots {
                let _ = Stats::of(&measure::surface_distances(s, &idx));
            }
            err = Stats::of(&measure::correspondence_errors(
                r.positions(),
                &face.truth.positions,
                &cov,
            ))
            .mean;
            m.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (a, b, c, m) = (
            common::median(a),
            common::median(b),
            common::median(c),
            common::median(m),
        );
        println!(
            "{name:<8} tps {a:.1} ms, refit {b:.1} ms, icp {c:.1} ms ({} iterations); tps+refit+icp {:.1} ms; measure {m:.1} ms; correspondence error {err:.2} mm",
            p.icp.iterations,
            a + b + c
        );
    }
    println!(
        "peak resident memory {:.0} MiB",
        common::status_mib("VmHWM:")
    );
    std::fs::remove_dir_all(dir).ok();
}
