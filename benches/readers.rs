//! Wall time of the mesh readers on a BJUT-size synthetic scan.
//!
//! `cargo bench --bench readers -- [--repeat N]` generates one
//! 65,000-vertex synthetic scan, writes it in every format the project
//! reads (BJUT text, OFF, OBJ, binary PLY, binary STL) and times `io::read_mesh` on
//! each file (the file read from the page cache included), printing the
//! median and the range over the repeats of the wall time and of the
//! thread's time on a processor (`/proc/thread-self/schedstat`, which a
//! busy machine inflates less than the wall time). Nothing is asserted.

mod common;

use facecorpus::io;
use facecorpus::synth::{self, SynthOptions};
use std::time::Instant;

/// Nanoseconds this thread has run on a processor (NaN where unknown).
fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or(f64::NAN)
}

/// "median (min-max)" of `v` (the median as [`common::median`] takes it).
fn spread(v: Vec<f64>) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{:>7.1} ms ({:.1}-{:.1})", common::median(v), lo, hi)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let repeat: usize =
        common::arg(&args, "--repeat").map_or(21, |v| v.parse().expect("--repeat takes a count"));
    let opts = SynthOptions {
        faces: 1,
        ..Default::default()
    };
    let face = synth::generate_face(0, &opts).expect("synthetic face");
    let dir = std::env::temp_dir().join(format!("facecorpus-readers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    println!(
        "scan: {} vertices, {} triangles, colours {}; median (min-max) of {repeat} reads",
        face.scan.n_vertices(),
        face.scan.n_triangles(),
        face.scan.colors.is_some()
    );
    for name in ["face.txt", "face.off", "face.obj", "face.ply", "face.stl"] {
        let path = dir.join(name);
        if name.ends_with(".stl") {
            // (`write_mesh` refuses STL, which loses the vertex order.)
            std::fs::write(&path, io::stl::to_bytes(&face.scan)).expect("write");
        } else {
            io::write_mesh(&path, &face.scan).expect("write");
        }
        let mb = std::fs::metadata(&path).map_or(0.0, |m| m.len() as f64 / 1e6);
        let (mut wall, mut cpu) = (Vec::new(), Vec::new());
        for _ in 0..repeat {
            let (t, c) = (Instant::now(), cpu_ns());
            let m = io::read_mesh(&path, None, &Default::default()).expect("read");
            cpu.push((cpu_ns() - c) / 1e6);
            wall.push(t.elapsed().as_secs_f64() * 1e3);
            // (STL keeps the vertices that are in a triangle.)
            assert_eq!(m.n_triangles(), face.scan.n_triangles());
        }
        println!(
            "{name:<10} {mb:>5.1} MB  wall {}  cpu {}",
            spread(wall),
            spread(cpu)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
