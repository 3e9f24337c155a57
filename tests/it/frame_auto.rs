//! `up = "auto"`: the frame search (`pose::estimate_frame`) on cleaned
//! scans read in each of the 24 axis frames, and on scans also tilted by
//! 20 degrees about a random axis. The ignored `measure_frame` prints the
//! table of docs/pose.md ("up = auto") over every face the project has;
//! `FC_TUNING=1` runs the tuning sets only (the demo's synthetic faces and
//! MeshMonk SIMPOP 1-22), which alone chose the search; `FC_STRESS=1` the
//! stress benchmark's faces only.

use crate::common;

use facecorpus::frame::{FrameTransform, SignedAxis};
use facecorpus::landmarks::pose::{self, rotation, FrameFound};
use facecorpus::mesh::Mesh;
use facecorpus::synth::{self, sfm, SynthOptions};
use std::path::Path;
use std::time::Instant;

/// The 24 frames (up, front) of signed input axes.
fn frames() -> Vec<(SignedAxis, SignedAxis)> {
    let axes: Vec<SignedAxis> = ["+x", "-x", "+y", "-y", "+z", "-z"]
        .iter()
        .map(|a| a.parse().unwrap())
        .collect();
    let mut out = Vec::new();
    for u in &axes {
        for f in &axes {
            if u.axis != f.axis {
                out.push((*u, *f));
            }
        }
    }
    out
}

/// A canonical mesh as a file in the frame (up, front) would hold it.
fn as_stored(m: &Mesh, up: SignedAxis, front: SignedAxis) -> Mesh {
    let t = FrameTransform::new(up, front, 1.0).unwrap();
    let mut s = m.clone();
    for p in &mut s.positions {
        *p = t.invert(*p);
    }
    s
}

/// The scan cleaned as the build cleans it before the frame search.
fn cleaned(m: Mesh) -> Mesh {
    facecorpus::pipeline::prepare_mesh(m, Default::default(), &Default::default(), Path::new("x"))
        .unwrap()
        .mesh
}

fn search(m: &Mesh) -> Option<FrameFound> {
    pose::estimate_frame(m, &m.vertex_normals())
}

#[test]
fn a_face_stored_in_any_of_the_24_frames_is_found_in_it() {
    let m = cleaned(common::demo_face(3));
    for (up, front) in frames() {
        let f = search(&as_stored(&m, up, front)).unwrap();
        assert_eq!((f.up, f.front), (up, front), "stored {up}/{front}: {f:?}");
        assert!(f.up_off_deg < 10.0, "{f:?}");
    }
}

#[test]
fn a_real_scan_stored_sideways_and_tilted_is_found_in_its_frame() {
    // james (menpo3d) and DemoFace_10K (MeshMonk), +y up and +z front as
    // stored; here read as if stored -x up, +y front and turned 20 degrees.
    for rel in ["menpo3d/james.obj", "meshmonk/DemoFace_10K.obj"] {
        let m = cleaned(common::real_in_canonical_frame(rel));
        let (up, front): (SignedAxis, SignedAxis) = ("-x".parse().unwrap(), "+y".parse().unwrap());
        let mut s = as_stored(&m, up, front);
        let r = rotation([0.3, 1.0, -0.4], 20.0);
        for p in &mut s.positions {
            *p = pose::rotate(&r, *p);
        }
        let f = search(&s).unwrap();
        assert_eq!((f.up, f.front), (up, front), "{rel}: {f:?}");
    }
}

/// A tilt of 20 degrees about a random axis (xorshift from `seed`).
fn tilt(seed: u64) -> [[f64; 3]; 3] {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut r = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % 20_001) as f64 / 10_000.0 - 1.0
    };
    rotation([r(), r(), r()], 20.0)
}

/// One set's counts.
#[derive(Default)]
struct Tally {
    runs: usize,
    right: usize,
    tilted_runs: usize,
    tilted_right: usize,
    /// Least ratio of the other frame's RMS to the chosen's, over the
    /// right answers.
    least_margin: f64,
    largest_off: f64,
    ms: Vec<f64>,
}

fn measure(name: &str, m: &Mesh, seed: u64, t: &mut Tally) {
    if t.runs == 0 {
        t.least_margin = f64::INFINITY;
    }
    for (i, (up, front)) in frames().into_iter().enumerate() {
        let s = as_stored(m, up, front);
        let clock = Instant::now();
        let f = search(&s);
        t.ms.push(clock.elapsed().as_secs_f64() * 1e3);
        t.runs += 1;
        match f {
            Some(f) if (f.up, f.front) == (up, front) => {
                t.right += 1;
                if let Some((o, _)) = f.other {
                    t.least_margin = t.least_margin.min(o / f.rms_mm);
                }
                t.largest_off = t.largest_off.max(f.up_off_deg);
            }
            other => println!("    {name} stored {up}/{front}: found {other:?}"),
        }
        // Every sixth frame also tilted by 20 degrees.
        if i % 6 == 0 {
            let r = tilt(seed * 31 + i as u64);
            let mut s = s.clone();
            for p in &mut s.positions {
                *p = pose::rotate(&r, *p);
            }
            t.tilted_runs += 1;
            match search(&s) {
                Some(f) if (f.up, f.front) == (up, front) => t.tilted_right += 1,
                other => println!("    {name} stored {up}/{front}, tilted 20: found {other:?}"),
            }
        }
    }
}

fn summary(set: &str, t: &mut Tally) {
    t.ms.sort_by(f64::total_cmp);
    println!(
        "| {set} | {} of {} | {} of {} | {:.2} | {:.1} | {:.0} |",
        t.right,
        t.runs,
        t.tilted_right,
        t.tilted_runs,
        t.least_margin,
        t.largest_off,
        t.ms[t.ms.len() / 2]
    );
}

#[test]
#[ignore]
fn measure_frame() {
    let quick = std::env::var_os("FC_QUICK").is_some();
    let n = |k: usize| if quick { k.min(3) } else { k };
    // FC_STRESS=1: the stress benchmark's rows only.
    let stress_only = std::env::var_os("FC_STRESS").is_some();
    let n = |k: usize| if stress_only { 0 } else { n(k) };
    let mut table: Vec<(String, Tally)> = Vec::new();
    let mut t = Tally::default();
    for k in 0..n(24) {
        measure(
            &format!("demo {k}"),
            &cleaned(common::demo_face(k)),
            k as u64,
            &mut t,
        );
    }
    table.push(("synthetic, demo recipe (tuning)".into(), t));
    let mut t = Tally::default();
    for k in 1..=n(22) {
        let rel = format!("meshmonk/simulated/SIMPOP_{k:02}.obj");
        let m = cleaned(common::real_in_canonical_frame(&rel));
        measure(&format!("SIMPOP {k}"), &m, 200 + k as u64, &mut t);
    }
    table.push(("MeshMonk SIMPOP 1-22 (tuning)".into(), t));
    if std::env::var_os("FC_TUNING").is_none() {
        let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
        let opts = sfm::SfmDatasetOptions {
            faces: 150,
            ..Default::default()
        };
        let mut t = Tally::default();
        for k in 0..n(30) {
            let m = cleaned(sfm::dataset_face(&model, k, &opts).unwrap().scan);
            measure(&format!("Surrey {k}"), &m, 100 + k as u64, &mut t);
        }
        table.push(("Surrey re-scans (first 30)".into(), t));
        let mut t = Tally::default();
        if !stress_only {
            let m = cleaned(common::real_in_canonical_frame("meshmonk/Template.obj"));
            measure("Template", &m, 200, &mut t);
        }
        for k in (23..=45).take(n(23)) {
            let rel = format!("meshmonk/simulated/SIMPOP_{k:02}.obj");
            let m = cleaned(common::real_in_canonical_frame(&rel));
            measure(&format!("SIMPOP {k}"), &m, 200 + k as u64, &mut t);
        }
        table.push(("MeshMonk Template + SIMPOP 23-45".into(), t));
        let mut t = Tally::default();
        for (k, rel) in ["menpo3d/james.obj", "meshmonk/DemoFace_10K.obj"]
            .iter()
            .enumerate()
            .filter(|_| !stress_only)
        {
            let m = cleaned(common::real_in_canonical_frame(rel));
            measure(rel, &m, 300 + k as u64, &mut t);
        }
        table.push(("real scans: james, DemoFace_10K".into(), t));
        // The stress benchmark's held-out faces (recipes/stress.toml), one
        // row per variation: its pose faces are already turned by up to
        // 20 degrees and shifted.
        use facecorpus::synth::stress::{self, StressOptions, Variation};
        let opts = StressOptions {
            model: common::samples().join("sfm"),
            faces: 5,
            seed: 15,
            ..Default::default()
        };
        for v in Variation::ALL {
            let mut t = Tally::default();
            for k in 0..if quick { 1 } else { opts.faces } {
                let m = cleaned(stress::stress_face(&opts, v, k).unwrap().scan);
                measure(
                    &format!("stress {} {k}", v.as_str()),
                    &m,
                    400 + k as u64,
                    &mut t,
                );
            }
            table.push((format!("stress: {}", v.as_str()), t));
        }
    }
    println!("| set | frame found (24 frames a face) | also tilted 20 degrees | least RMS margin to another frame | largest tilt left (deg) | median ms |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (set, t) in &mut table {
        if t.runs > 0 {
            summary(set, t);
        }
    }
}

/// The build with `up = "auto"`: a folder of synthetic scans, each stored
/// in another frame (mesh, landmark file and dense truth turned alike),
/// registers exactly as the same scans stored upright with the frame
/// declared, and `faces.parquet` says which frame was found for each.
#[test]
fn a_folder_of_scans_stored_in_other_frames_builds_as_if_each_frame_were_declared() {
    use facecorpus::pipeline::{self, BuildOptions};
    use facecorpus::recipe::Plan;
    let dir = common::tempdir("frame-auto-build");
    let opts = SynthOptions {
        faces: 4,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 5,
        ..Default::default()
    };
    synth::write_dataset(&dir.join("upright"), &opts).unwrap();
    let stored = ["+y/+z", "-x/+y", "+z/-y", "-z/+x"];
    std::fs::create_dir_all(dir.join("turned")).unwrap();
    for f in ["reference.off", "reference.landmarks.json"] {
        std::fs::copy(dir.join("upright").join(f), dir.join("turned").join(f)).unwrap();
    }
    for (k, axes) in stored.iter().enumerate() {
        let (up, front) = axes.split_once('/').unwrap();
        let t = FrameTransform::new(up.parse().unwrap(), front.parse().unwrap(), 1.0).unwrap();
        let mut f = synth::generate_face(k, &opts).unwrap();
        for p in f
            .scan
            .positions
            .iter_mut()
            .chain(f.truth.positions.iter_mut())
        {
            *p = t.invert(*p);
        }
        for p in f.landmarks.0.values_mut() {
            *p = t.invert(*p);
        }
        synth::write_face(&dir.join("turned"), &synth::face_name(k), &f).unwrap();
    }
    let recipe = |name: &str, frame: &str| {
        let r = dir.join(format!("{name}.toml"));
        std::fs::write(
            &r,
            format!(
                "[corpus]\nname = \"t\"\noutput = \"{name}-corpus\"\n\n[input]\nfolder = \"{name}\"\nglob = \"face_*.txt\"\ntruth = \"{{stem}}.truth.off\"\n{frame}\n[reference]\nmesh = \"{name}/reference.off\"\n{}\n[landmarks]\nsource = \"file\"\n",
                if frame.is_empty() { "" } else { "up = \"+z\"\nfront = \"+y\"\n" }
            ),
        )
        .unwrap();
        Plan::load(&r).unwrap()
    };
    let run = |plan: &Plan| {
        pipeline::build(
            plan,
            &BuildOptions {
                quiet: true,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let declared = run(&recipe("upright", ""));
    let auto = run(&recipe("turned", "up = \"auto\"\n"));
    assert_eq!(declared.faces_ok, 4, "{:?}", declared.rejected);
    assert_eq!(auto.faces_ok, 4, "{:?}", auto.rejected);
    // The summary the command line prints from: each frame with its scan.
    assert!(declared.frames.is_empty());
    for (k, axes) in stored.iter().enumerate() {
        assert_eq!(
            auto.frames.get(*axes),
            Some(&vec![synth::face_name(k)]),
            "{:?}",
            auto.frames
        );
    }
    let bytes = |c: &str, f: &str| std::fs::read(dir.join(c).join(f)).unwrap();
    assert!(
        bytes("upright-corpus", "shapes.parquet") == bytes("turned-corpus", "shapes.parquet"),
        "the registered shapes differ"
    );
    let frames = |c: &str| -> Vec<Option<String>> {
        common::read_faces_str(&dir.join(c), "frame")
            .into_iter()
            .map(|(_, f)| f)
            .collect()
    };
    assert_eq!(frames("upright-corpus"), vec![None; 4]);
    assert_eq!(
        frames("turned-corpus"),
        stored
            .iter()
            .map(|s| Some(s.to_string()))
            .collect::<Vec<_>>()
    );
}

/// A recipe that gives a front with `up = "auto"`, or leaves the
/// reference's axes to a folder of auto frames, names the key and what to
/// write.
#[test]
fn auto_frames_refuse_a_given_front_and_need_the_reference_axes() {
    use facecorpus::recipe::Plan;
    let dir = common::tempdir("frame-auto-recipe");
    let load = |input: &str, reference: &str| {
        let r = dir.join("r.toml");
        std::fs::write(
            &r,
            format!("[corpus]\nname = \"t\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\n{input}\n[reference]\nmesh = \"ref.off\"\n{reference}"),
        )
        .unwrap();
        Plan::load(&r)
            .map(|p| p.frame_auto)
            .map_err(|e| e.to_string())
    };
    let e = load(
        "up = \"auto\"\nfront = \"+z\"\n",
        "up = \"+y\"\nfront = \"+z\"\n",
    )
    .unwrap_err();
    assert!(
        e.contains("input.up") && e.contains("leave the front out"),
        "{e}"
    );
    let e = load("up = \"auto\"\n", "").unwrap_err();
    assert!(
        e.contains("reference.up") && e.contains("reference.front"),
        "{e}"
    );
    assert_eq!(
        load("up = \"auto\"\n", "up = \"+y\"\nfront = \"+z\"\n"),
        Ok(true)
    );
    assert_eq!(load("up = \"+y\"\nfront = \"+z\"\n", ""), Ok(false));
}

/// `detect --up auto` on james as stored (+y up, +z front) finds that
/// frame and the same landmarks as `--up +y --front +z`, written in the
/// scan's own axes.
#[test]
fn detect_with_up_auto_finds_the_frame_and_the_declared_landmarks() {
    let samples = common::samples();
    let d = common::tempdir("frame-auto-detect");
    let run = |args: &[&str], out: &Path| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
            .arg("detect")
            .args(args)
            .arg("--out")
            .arg(out)
            .arg(samples.join("menpo3d/james.obj"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{args:?}: {err}");
        (std::fs::read(out).unwrap(), err)
    };
    let (declared, _) = run(&["--up", "+y", "--front", "+z"], &d.join("declared.json"));
    let (auto, err) = run(&["--up", "auto"], &d.join("auto.json"));
    assert!(err.contains("frame found: up +y, front +z"), "{err}");
    assert_eq!(declared, auto);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(["detect", "--up", "auto", "--front", "+z", "--out"])
        .arg(d.join("x.json"))
        .arg(samples.join("menpo3d/james.obj"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("leave the front out"),
        "{err}"
    );
    assert!(!d.join("x.json").exists());
}

/// `register --up auto`: MeshMonk's template onto DemoFace_10K (both +y
/// up, +z front as stored), each mesh's frame found by the search, writes
/// the bytes `--up +y --front +z` writes, and the report says both frames.
#[test]
fn register_with_up_auto_writes_what_the_declared_frame_writes() {
    let m = common::samples().join("meshmonk");
    let d = common::tempdir("frame-auto-register");
    let run = |axes: &[&str], name: &str| {
        let out = d.join(format!("{name}.obj"));
        let report = d.join(format!("{name}.json"));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
            .arg("register")
            .arg(m.join("DemoFace_10K.obj"))
            .arg("--reference")
            .arg(m.join("Template.obj"))
            .arg("--landmarks")
            .arg(m.join("DemoFace.landmarks.json"))
            .args(axes)
            .arg("--out")
            .arg(&out)
            .arg("--report")
            .arg(&report)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        (std::fs::read(&out).unwrap(), r)
    };
    let (declared, r) = run(&["--up", "+y", "--front", "+z"], "declared");
    assert!(
        r["frame"].is_null() && r["reference_frame"].is_null(),
        "{r}"
    );
    let (auto, r) = run(&["--up", "auto"], "auto");
    assert!(declared == auto, "the registered faces differ");
    for k in ["frame", "reference_frame"] {
        assert_eq!(
            (r[k]["up"].as_str(), r[k]["front"].as_str()),
            (Some("+y"), Some("+z")),
            "{k}: {r}"
        );
    }
}

/// A sphere of a head's size is still refused as not a face when the
/// frame is left to the search: `auto` finds an orientation for anything,
/// and the face check after it judges the result.
#[test]
fn a_sphere_with_up_auto_is_refused_as_not_a_face() {
    let d = common::tempdir("frame-auto-sphere");
    let scan = d.join("sphere.off");
    facecorpus::io::write_mesh(
        &scan,
        &facecorpus::geometry::primitives::icosphere(5, 100.0),
    )
    .unwrap();
    let out = d.join("sphere.landmarks.json");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(["detect", "--up", "auto", "--out"])
        .arg(&out)
        .arg(&scan)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("not a face (face check, in the frame"),
        "{err}"
    );
    assert!(!out.exists());
}

/// `info --frame` says which axes to declare: james is stored +y up, +z
/// front; without `--frame` nothing is searched.
#[test]
fn info_with_frame_names_the_axes_to_declare() {
    let james = common::samples().join("menpo3d/james.obj");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
            .arg("info")
            .arg(&james)
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let text = run(&["--frame"]);
    assert!(
        text.contains("frame      up +y, front +z")
            && text.contains("declare up = \"+y\", front = \"+z\""),
        "{text}"
    );
    let json: serde_json::Value = serde_json::from_str(&run(&["--frame", "--json"])).unwrap();
    assert_eq!(json["frame"]["up"], "+y", "{json}");
    assert_eq!(json["frame"]["front"], "+z", "{json}");
    assert!(!run(&[]).contains("frame "));
    assert!(
        serde_json::from_str::<serde_json::Value>(&run(&["--json"])).unwrap()["frame"].is_null()
    );
}
