//! `build-corpus register`: the one-scan command on the build's own code.

use crate::common;

use facecorpus::pipeline::{self, BuildOptions};
use facecorpus::recipe::Plan;
use facecorpus::synth::{self, SynthOptions};
use std::path::Path;
use std::process::{Command, Output};

fn exe(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_scan_registered_onto_itself_comes_back_unchanged() {
    let d = common::samples().join("meshmonk");
    let dir = common::tempdir("self");
    let out = dir.join("out.off");
    let report = dir.join("report.json");
    let t = d.join("Template.obj");
    let o = exe(&[
        "register",
        s(&t),
        "--reference",
        s(&t),
        "--landmarks",
        s(&d.join("Template.landmarks.json")),
        "--out",
        s(&out),
        "--report",
        s(&report),
        "--up",
        "+y",
        "--front",
        "+z",
        "--smooth-iterations",
        "0",
        "--despike-iterations",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = facecorpus::io::read_mesh(&t, None, &Default::default()).unwrap();
    let b = facecorpus::io::read_mesh(&out, None, &Default::default()).unwrap();
    assert_eq!(a.n_vertices(), b.n_vertices());
    assert_eq!(a.triangles, b.triangles);
    let worst = a
        .positions
        .iter()
        .zip(&b.positions)
        .map(|(p, q)| facecorpus::mesh::dist(*p, *q))
        .fold(0.0, f64::max);
    // f32 output rounding of coordinates up to ~150 mm is below 1e-5 mm.
    assert!(worst < 1e-4, "a vertex moved by {worst} mm");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["landmarks_used"].as_array().unwrap().len(), 5);
    assert!(r["steps"].as_array().unwrap().len() >= 2);
    assert!(r["ms"]["icp"].as_f64().is_some());
}

#[test]
fn register_writes_the_build_s_registered_face_byte_for_byte_and_the_same_errors() {
    let dir = common::tempdir("register-vs-build");
    let scans = dir.join("scans");
    let opts = SynthOptions {
        faces: 2,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 9,
        ..Default::default()
    };
    synth::write_dataset(&scans, &opts).unwrap();
    let good = std::fs::read_to_string(scans.join("face_000.txt")).unwrap();
    let cut = good.len() / 3;
    std::fs::write(scans.join("face_cut.txt"), &good[..cut]).unwrap();
    std::fs::copy(
        scans.join("face_000.landmarks.json"),
        scans.join("face_cut.landmarks.json"),
    )
    .unwrap();
    let recipe = dir.join("recipe.toml");
    std::fs::write(
        &recipe,
        "[corpus]\nname = \"t\"\noutput = \"out\"\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\n[reference]\nmesh = \"scans/reference.off\"\n[landmarks]\nsource = \"file\"\n",
    )
    .unwrap();
    let plan = Plan::load(&recipe).unwrap();
    let summary = pipeline::build(
        &plan,
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(summary.faces_ok, 2);

    let out = dir.join("face_000.registered.off");
    let o = exe(&[
        "register",
        s(&scans.join("face_000.txt")),
        "--reference",
        s(&scans.join("reference.off")),
        "--landmarks",
        s(&scans.join("face_000.landmarks.json")),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(dir.join("out/meshes/face_000.off")).unwrap(),
        "register and the build disagree"
    );

    // The truncated scan: the command fails with the build's own reason.
    let (_, why) = summary
        .rejected
        .iter()
        .find(|(id, _)| id == "face_cut")
        .unwrap();
    let o = exe(&[
        "register",
        s(&scans.join("face_cut.txt")),
        "--reference",
        s(&scans.join("reference.off")),
        "--landmarks",
        s(&scans.join("face_cut.landmarks.json")),
        "--out",
        s(&dir.join("cut.off")),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(why.message.as_str()),
        "register said {err}, the build said {why}"
    );
    assert!(!dir.join("cut.off").exists());

    // Without landmarks (and without a model) the command detects the
    // expert rules' landmarks and registers on them; the report says which.
    let report = dir.join("x.report.json");
    let o = exe(&[
        "register",
        s(&scans.join("face_000.txt")),
        "--reference",
        s(&scans.join("reference.off")),
        "--out",
        s(&dir.join("x.off")),
        "--report",
        s(&report),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let x = facecorpus::io::read_mesh(&dir.join("x.off"), None, &Default::default()).unwrap();
    let reference =
        facecorpus::io::read_mesh(&scans.join("reference.off"), None, &Default::default()).unwrap();
    assert_eq!(x.n_vertices(), reference.n_vertices());
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let found = r["detected"]["landmarks"].as_object().unwrap();
    assert!(
        found.contains_key("pronasal") && found.contains_key("nasion"),
        "{found:?}"
    );
    assert!(
        !found.contains_key("exocanthion_right"),
        "no model, no eye corners"
    );
    let used = r["landmarks_used"].as_array().unwrap();
    assert!(
        used.len() >= 4 && !used.iter().any(|n| n == "cervical_right"),
        "{used:?}"
    );
}

#[test]
fn a_corpus_s_shape_model_guides_register_and_a_foreign_one_is_refused() {
    let dir = common::tempdir("model-prior");
    let scans = dir.join("scans");
    let opts = SynthOptions {
        faces: 5,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 9,
        ..Default::default()
    };
    synth::write_dataset(&scans, &opts).unwrap();
    let recipe = dir.join("recipe.toml");
    std::fs::write(
        &recipe,
        "[corpus]\nname = \"t\"\noutput = \"out\"\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\n[reference]\nmesh = \"scans/reference.off\"\n[landmarks]\nsource = \"file\"\n[split]\ntest_fraction = 0.0\n",
    )
    .unwrap();
    let plan = Plan::load(&recipe).unwrap();
    let opts = BuildOptions {
        quiet: true,
        ..Default::default()
    };
    assert_eq!(pipeline::build(&plan, &opts).unwrap().faces_ok, 5);
    let corpus = dir.join("out");
    assert!(corpus.join("model/shape-model.npz").is_file());
    let register = |prior: &Path, out: &Path, report: &Path| {
        exe(&[
            "register",
            s(&scans.join("face_000.txt")),
            "--reference",
            s(&scans.join("reference.off")),
            "--landmarks",
            s(&scans.join("face_000.landmarks.json")),
            "--model-prior",
            s(prior),
            "--out",
            s(out),
            "--report",
            s(report),
        ])
    };
    let (out, report) = (dir.join("guided.off"), dir.join("guided.json"));
    // The corpus folder, its model/ and the .npz name the same model.
    for prior in [
        corpus.clone(),
        corpus.join("model"),
        corpus.join("model/shape-model.npz"),
    ] {
        let o = register(&prior, &out, &report);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        // Four components: too few to guide well, and it says so.
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("has 4 components (from at most 5 faces)"), "{e}");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let phases: Vec<&str> = r["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["phase"].as_str().unwrap())
        .collect();
    assert_eq!(&phases[..3], ["tps", "refit", "prior"], "{phases:?}");
    assert!(r["ms"]["prior"].as_f64().is_some());
    let guided = facecorpus::io::read_mesh(&out, None, &Default::default()).unwrap();
    let plain = facecorpus::io::read_mesh(
        &corpus.join("meshes/face_000.off"),
        None,
        &Default::default(),
    )
    .unwrap();
    assert_eq!(guided.n_vertices(), plain.n_vertices());
    assert_eq!(guided.triangles, plain.triangles);
    // The guided face is another registration of the same scan: it moved,
    // but stays on the scan (the report's final distance).
    assert!(guided.positions != plain.positions);
    assert!(
        r["distance"]["mean"].as_f64().unwrap() < 0.5,
        "{}",
        r["distance"]
    );

    // A folder without a model, and a model of another reference.
    let o = register(&scans, &out, &report);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("no shape model here"), "{e}");
    let mm = common::samples().join("meshmonk");
    let o = exe(&[
        "register",
        s(&mm.join("Template.obj")),
        "--reference",
        s(&mm.join("Template.obj")),
        "--landmarks",
        s(&mm.join("Template.landmarks.json")),
        "--up",
        "+y",
        "--front",
        "+z",
        "--model-prior",
        s(&corpus),
        "--out",
        s(&dir.join("foreign.off")),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("another reference"), "{e}");
}
