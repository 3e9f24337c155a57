//! The whole build, end to end, on BJUT-size synthetic faces (issue 18).
//!
//! `cargo bench --bench build -- [--faces N] [--vertices V] [--threads T]
//! [--dir DIR]` generates N synthetic scans of V vertices (default 24 of
//! 65,000, the demo's) with their landmark files and dense truth, then runs,
//! as a user's `build-corpus` would:
//!
//! 1. `train`: the landmark detector on the train split (its own output
//!    folder, so that the build below computes every stage itself);
//! 2. `build`: every face's whole chain (ingest to measure, features and
//!    detection included) into an empty output folder, with the model of 1;
//! 3. `rebuild`: the same recipe again, nothing changed.
//!
//! It prints, as Markdown, each phase's wall time and peak resident memory
//! (Linux `VmHWM`, reset between phases), the time per stage and face (the
//! sum over the build's faces, so on T threads the per-face figures add
//! up to about T times the wall time per face), the wall time per face, and
//! what 500 faces would take at that rate on T threads (the training is a
//! fixed cost and is left out of it). Nothing is asserted; the phases'
//! outputs are deterministic, their timings are not.
//!
//! The folder is a fresh one under the system's temporary folder unless
//! `--dir` names one (it must not exist yet); it is removed at the end
//! unless `--dir` was given.

mod common;

use facecorpus::corpus::record::STAGES;
use facecorpus::pipeline::{self, BuildOptions};
use facecorpus::recipe::Plan;
use facecorpus::synth::{self, SynthOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Resets the peak resident memory to the current one (Linux).
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The benchmark's recipe: the demo's settings on the generated scans,
/// writing into `output` with the model at `model.json`.
fn recipe(output: &str) -> String {
    format!(
        r#"[corpus]
name = "facecorpus-bench"
version = "0.1.0"
output = "{output}"

[input]
folder = "scans"
glob = "face_*.txt"
landmarks = "{{stem}}.landmarks.json"
truth = "{{stem}}.truth.off"

[reference]
mesh = "scans/reference.off"

[smooth]
iterations = 10
lambda = 0.5
mu = -0.51

[landmarks]
model = "model.json"

[register]
preset = "default"

[split]
test_fraction = 0.3333333333333333
seed = 1
"#
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| common::arg(&args, k);
    let faces: usize = get("--faces").map_or(24, |v| v.parse().expect("--faces N"));
    let vertices: usize = get("--vertices").map_or(65_000, |v| v.parse().expect("--vertices V"));
    let threads: usize = get("--threads").map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |v| v.parse().expect("--threads T"),
    );
    let keep = get("--dir").map(PathBuf::from);
    let dir = keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("facecorpus-bench-build-{}", std::process::id()))
    });
    assert!(
        !dir.exists(),
        "{} exists: name a folder that does not exist yet",
        dir.display()
    );
    std::fs::create_dir_all(&dir).expect("create the benchmark folder");
    let opts = BuildOptions {
        threads: Some(threads),
        quiet: true,
        ..Default::default()
    };

    reset_peak();
    let t = Instant::now();
    let synth_opts = SynthOptions {
        faces,
        scan_vertices: vertices,
        seed: 1,
        ..SynthOptions::default()
    };
    synth::write_dataset(&dir.join("scans"), &synth_opts).expect("generate the scans");
    let generate = (t.elapsed().as_secs_f64(), common::status_mib("VmHWM:"));

    let write = |name: &str, output: &str| -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, recipe(output)).expect("write the recipe");
        p
    };
    let train_recipe = write("train.toml", "train-corpus");
    let build_recipe = write("build.toml", "corpus");
    let load = |p: &Path| Plan::load(p).unwrap_or_else(|e| panic!("{e}"));

    reset_peak();
    let t = Instant::now();
    let trained = pipeline::train(&load(&train_recipe), &opts).unwrap_or_else(|e| panic!("{e}"));
    let train = (t.elapsed().as_secs_f64(), common::status_mib("VmHWM:"));

    reset_peak();
    let plan = load(&build_recipe);
    let t = Instant::now();
    let s = pipeline::build(&plan, &opts).unwrap_or_else(|e| panic!("{e}"));
    let build = (t.elapsed().as_secs_f64(), common::status_mib("VmHWM:"));

    reset_peak();
    let t = Instant::now();
    let again = pipeline::build(&plan, &opts).unwrap_or_else(|e| panic!("{e}"));
    let rebuild = (t.elapsed().as_secs_f64(), common::status_mib("VmHWM:"));

    println!(
        "{faces} synthetic faces of {vertices} vertices, {threads} threads; {} registered, \
         {} rejected; the detector trained on {} faces\n",
        s.faces_ok,
        s.rejected.len(),
        trained.report.faces,
    );
    println!("| phase | wall (s) | peak memory (MiB) |");
    println!("|---|---:|---:|");
    for (name, (sec, mib)) in [
        ("generate the scans", generate),
        ("train the detector", train),
        ("build, every stage computed", build),
        ("rebuild, nothing changed", rebuild),
    ] {
        println!("| {name} | {sec:.1} | {mib:.0} |");
    }
    println!("\n| stage | ms per face (one thread) | share |");
    println!("|---|---:|---:|");
    let total: f64 = s.stage_ms.values().sum();
    for st in STAGES {
        if let Some(ms) = s.stage_ms.get(st) {
            let n = s.stage_runs.get(st).copied().unwrap_or(0).max(1);
            println!(
                "| {st} | {:.0} | {:.0} % |",
                ms / n as f64,
                100.0 * ms / total.max(f64::MIN_POSITIVE)
            );
        }
    }
    let per_face = build.0 / faces as f64;
    println!(
        "| all stages | {:.0} | |\n\nbuild wall time per face on {threads} threads: {per_face:.2} s; \
         500 faces at this rate: {:.1} min (training not included); rebuild with nothing \
         changed: {} faces reused",
        total / faces as f64,
        500.0 * per_face / 60.0,
        again.reused
    );
    if keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
