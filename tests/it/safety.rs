//! The build never loses a user's data (issue 16): it owns only the output
//! folders it made and deletes only files its own manifest lists; it never
//! writes into its inputs; one build at a time holds an output folder; a
//! failed or interrupted publish leaves the previous corpus whole; every
//! face rejected is an error that keeps the previous corpus; the default
//! glob takes scans only; temporary files do not pile up; and the command
//! line refuses versions and thread counts it cannot honour.

use crate::common;

use facecorpus::pipeline::{self, BuildOptions, BuildSummary};
use facecorpus::recipe::Plan;
use facecorpus::synth::{self, SynthOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Two small synthetic faces: a build takes about a second.
fn tiny() -> SynthOptions {
    SynthOptions {
        faces: 2,
        scan_vertices: 3_000,
        reference_vertices: 1_200,
        seed: 3,
        ..Default::default()
    }
}

/// A folder-mode recipe at `<dir>/recipe.toml` with the given `[corpus]`
/// output and `[input]` folder (relative to `dir`), the synthetic
/// reference in the scan folder and the scans' landmark files.
fn recipe_with(dir: &Path, output: &str, folder: &str, extra: &str) -> PathBuf {
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        format!(
            "[corpus]\nname = \"t\"\noutput = \"{output}\"\n\n[input]\nfolder = \"{folder}\"\nglob = \"face_*.txt\"\n\n[reference]\nmesh = \"{folder}/reference.off\"\n\n[landmarks]\nsource = \"file\"\n{extra}"
        ),
    )
    .unwrap();
    r
}

/// The usual layout: scans in `<dir>/scans`, the corpus in `<dir>/out`.
fn recipe(dir: &Path, extra: &str) -> PathBuf {
    recipe_with(dir, "out", "scans", extra)
}

fn scans(dir: &Path) -> PathBuf {
    let s = dir.join("scans");
    synth::write_dataset(&s, &tiny()).unwrap();
    s
}

fn try_build(r: &Path) -> facecorpus::Result<BuildSummary> {
    pipeline::build(
        &Plan::load(r)?,
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
}

fn build(r: &Path) -> BuildSummary {
    let s = try_build(r).unwrap();
    assert!(s.rejected.is_empty(), "{:?}", s.rejected);
    s
}

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_build-corpus")
}

fn run(args: &[&str]) -> Output {
    Command::new(exe()).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every file under `dir` (hidden ones too) with its blake3.
fn tree(dir: &Path) -> BTreeMap<String, String> {
    walkdir::WalkDir::new(dir)
        .into_iter()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_file())
        .map(|e| {
            (
                e.path()
                    .strip_prefix(dir)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned(),
                blake3::hash(&std::fs::read(e.path()).unwrap())
                    .to_hex()
                    .to_string(),
            )
        })
        .collect()
}

/// The corpus as its manifest describes it: the manifest's own hash and
/// every file it lists, each checked against its recorded hash.
fn corpus_bytes(out: &Path) -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut h = BTreeMap::new();
    h.insert(
        "manifest.json".to_string(),
        blake3::hash(text.as_bytes()).to_hex().to_string(),
    );
    for f in m["files"].as_array().unwrap() {
        let p = f["path"].as_str().unwrap();
        let b = std::fs::read(out.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
        assert_eq!(
            blake3::hash(&b).to_hex().as_str(),
            f["blake3"].as_str().unwrap(),
            "{p} does not match the manifest"
        );
        h.insert(p.to_string(), f["blake3"].as_str().unwrap().to_string());
    }
    h
}

/// A user's files, to plant in folders the build must not touch.
const USER_FILES: [(&str, &str); 4] = [
    (
        "meshes/my_scan.off",
        "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    ),
    ("features/mine.parquet", "my own table"),
    ("landmark_accuracy.md", "# my notes on accuracy\n"),
    ("notes.txt", "do not delete\n"),
];

fn plant(dir: &Path) {
    for (p, text) in USER_FILES {
        let p = dir.join(p);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
}

fn assert_planted(dir: &Path) {
    for (p, text) in USER_FILES {
        let got = std::fs::read_to_string(dir.join(p))
            .unwrap_or_else(|e| panic!("the user's {p} is gone: {e}"));
        assert_eq!(got, text, "the user's {p} was changed");
    }
}

// ---------------------------------------------------------------------------
// Item 1: the build owns only the output folders it made.

#[test]
fn an_existing_folder_the_build_did_not_make_is_refused_and_left_alone() {
    let dir = common::tempdir("safety-foreign");
    scans(&dir);
    let out = dir.join("out");
    plant(&out);
    let before = tree(&out);
    let r = recipe(&dir, "");
    let e = try_build(&r).unwrap_err().to_string();
    assert!(
        e.contains(&out.display().to_string()) && e.contains("not made by build-corpus"),
        "{e}"
    );
    assert_eq!(
        tree(&out),
        before,
        "the build touched a folder it does not own"
    );
    // The command line says the same and exits non-zero.
    let o = run(&[r.to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("empty folder"), "{}", stderr(&o));
    assert_eq!(tree(&out), before);
}

#[test]
fn output_equal_to_inside_or_around_the_scan_folder_is_refused() {
    let dir = common::tempdir("safety-overlap");
    let s = scans(&dir);
    let before = tree(&s);
    for (output, folder, why) in [
        ("scans", "scans", "the scan folder"),
        ("scans/corpus", "scans", "inside the scan folder"),
        (".", "scans", "holds the scan folder"),
    ] {
        let r = recipe_with(&dir, output, folder, "");
        let e = try_build(&r).unwrap_err().to_string();
        assert!(
            e.contains("corpus.output") && e.contains(why),
            "{output}: {e}"
        );
        assert_eq!(tree(&s), before, "{output}: the scans were touched");
        assert!(!s.join("corpus").exists() && !s.join("meshes").exists());
    }
    // The same through a symbolic link to the scan folder.
    std::os::unix::fs::symlink(&s, dir.join("link")).unwrap();
    let r = recipe_with(&dir, "link", "scans", "");
    let e = try_build(&r).unwrap_err().to_string();
    assert!(e.contains("the scan folder"), "{e}");
    // The reference inside the output folder would be overwritten by the
    // corpus's own reference.off.
    std::fs::create_dir_all(dir.join("out")).unwrap();
    std::fs::copy(s.join("reference.off"), dir.join("out/reference.off")).unwrap();
    std::fs::copy(
        s.join("reference.landmarks.json"),
        dir.join("out/reference.landmarks.json"),
    )
    .unwrap();
    let r = dir.join("recipe.toml");
    let text = std::fs::read_to_string(&r)
        .unwrap()
        .replace("output = \"link\"", "output = \"out\"")
        .replace(
            "mesh = \"scans/reference.off\"",
            "mesh = \"out/reference.off\"",
        );
    std::fs::write(&r, text).unwrap();
    let e = try_build(&r).unwrap_err().to_string();
    assert!(e.contains("reference.mesh") && e.contains("output"), "{e}");
}

#[test]
fn empty_root_and_home_outputs_are_refused() {
    let dir = common::tempdir("safety-root");
    scans(&dir);
    for output in ["", "/", "/.."] {
        let r = recipe_with(&dir, output, "scans", "");
        let e = Plan::load(&r)
            .map(|_| ())
            .and_then(|_| try_build(&r).map(|_| ()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("corpus.output"), "output = {output:?}: {e}");
    }
    // The home folder (here a stand-in, through $HOME).
    let home = dir.join("home");
    std::fs::create_dir_all(&home).unwrap();
    let r = recipe_with(&dir, "home", "scans", "");
    let o = Command::new(exe())
        .args([r.to_str().unwrap(), "--quiet"])
        .env("HOME", &home)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("home folder"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&home).unwrap().count(), 0);
}

#[test]
fn files_a_user_adds_to_the_corpus_folder_survive_rebuilds() {
    let dir = common::tempdir("safety-added");
    scans(&dir);
    let r = recipe(&dir, "");
    build(&r);
    let out = dir.join("out");
    plant(&out);
    // A rebuild that changes every mesh, and one that drops a face.
    build(&recipe(&dir, "[register.icp]\niterations = 2\n"));
    assert_planted(&out);
    std::fs::rename(
        dir.join("scans/face_001.txt"),
        dir.join("scans/face_001.txt.bak"),
    )
    .unwrap();
    build(&r);
    assert_planted(&out);
    assert!(!out.join("meshes/face_001.off").exists());
    corpus_bytes(&out);
}

#[test]
fn a_user_file_in_the_way_of_a_new_corpus_file_stops_the_build_before_it_publishes() {
    let dir = common::tempdir("safety-collide");
    scans(&dir);
    let r = recipe(&dir, "");
    build(&r);
    let out = dir.join("out");
    let before = corpus_bytes(&out);
    // The user's own meshes/face_002.off, then a scan face_002 is added.
    std::fs::write(out.join("meshes/face_002.off"), "mine\n").unwrap();
    let f = synth::generate_face(2, &SynthOptions { faces: 3, ..tiny() }).unwrap();
    synth::write_face(&dir.join("scans"), "face_002", &f).unwrap();
    let e = try_build(&r).unwrap_err().to_string();
    assert!(
        e.contains("meshes/face_002.off") && e.contains("move it"),
        "{e}"
    );
    assert_eq!(corpus_bytes(&out), before);
    assert_eq!(
        std::fs::read_to_string(out.join("meshes/face_002.off")).unwrap(),
        "mine\n"
    );
    // Moved away, the build goes through.
    std::fs::remove_file(out.join("meshes/face_002.off")).unwrap();
    assert_eq!(build(&r).faces_ok, 3);
}

// ---------------------------------------------------------------------------
// Item 11: the default glob takes scans only.

#[test]
fn the_default_glob_takes_scans_not_landmark_truth_or_unknown_files() {
    let dir = common::tempdir("safety-glob");
    let s = dir.join("scans");
    // Landmark files that a reader could parse (BJUT text) and the dense
    // truth of every scan lie beside the scans.
    synth::write_dataset(&s, &tiny()).unwrap();
    for k in 0..2 {
        std::fs::rename(
            s.join(format!("face_00{k}.landmarks.json")),
            s.join(format!("face_00{k}.lm.json")),
        )
        .unwrap();
    }
    std::fs::write(s.join("README.md"), "my scans\n").unwrap();
    std::fs::write(s.join("scanner.log"), "session 1\n").unwrap();
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        "[corpus]\nname = \"t\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\nlandmarks = \"{stem}.lm.json\"\ntruth = \"{stem}.truth.off\"\n\n[reference]\nmesh = \"scans/reference.off\"\n\n[landmarks]\nsource = \"file\"\n",
    )
    .unwrap();
    let plan = Plan::load(&r).unwrap();
    let found: Vec<String> = pipeline::discover(&plan)
        .unwrap()
        .into_iter()
        .map(|f| f.rel)
        .collect();
    assert_eq!(found, vec!["face_000.txt", "face_001.txt"]);
    let s = build(&r);
    assert_eq!((s.faces_ok, s.rejected.len()), (2, 0), "{:?}", s.rejected);
    // Without a truth pattern, the generator's `{stem}.truth.off` files
    // are still not scans.
    let text = std::fs::read_to_string(&r)
        .unwrap()
        .replace("truth = \"{stem}.truth.off\"\n", "");
    std::fs::write(&r, text).unwrap();
    let found: Vec<String> = pipeline::discover(&Plan::load(&r).unwrap())
        .unwrap()
        .into_iter()
        .map(|f| f.rel)
        .collect();
    assert_eq!(found, vec!["face_000.txt", "face_001.txt"]);
}

// ---------------------------------------------------------------------------
// Item 8: zero accepted faces keep the previous corpus; no scan is dropped
// silently.

#[test]
fn every_face_rejected_is_an_error_that_keeps_the_previous_corpus() {
    let dir = common::tempdir("safety-zero");
    scans(&dir);
    build(&recipe(&dir, ""));
    let out = dir.join("out");
    let before = corpus_bytes(&out);
    // Both scans become unreadable.
    for k in 0..2 {
        std::fs::write(dir.join(format!("scans/face_00{k}.txt")), "Vertices 3\n").unwrap();
    }
    let r = recipe(&dir, "");
    let o = run(&[r.to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("face_000") && err.contains("face_001") && err.contains("kept"),
        "{err}"
    );
    assert_eq!(corpus_bytes(&out), before);
}

#[test]
fn a_scan_that_cannot_be_read_is_a_rejected_face_not_a_dropped_one() {
    let dir = common::tempdir("safety-unreadable");
    let s = scans(&dir);
    // A scan reached through a symbolic link, one whose link is broken,
    // and a folder whose name looks like a scan.
    std::fs::copy(s.join("face_000.txt"), dir.join("elsewhere.txt")).unwrap();
    std::os::unix::fs::symlink(dir.join("elsewhere.txt"), s.join("face_linked.txt")).unwrap();
    std::fs::copy(
        s.join("face_000.landmarks.json"),
        s.join("face_linked.landmarks.json"),
    )
    .unwrap();
    std::os::unix::fs::symlink(dir.join("gone.txt"), s.join("face_broken.txt")).unwrap();
    std::fs::create_dir_all(s.join("face_folder.txt")).unwrap();
    let s = try_build(&recipe(&dir, "")).unwrap();
    assert_eq!(s.faces_ok, 3, "{:?}", s.rejected);
    let why: BTreeMap<_, _> = s.rejected.iter().cloned().collect();
    assert_eq!(
        why.keys().map(|k| k.as_str()).collect::<Vec<_>>(),
        vec!["face_broken", "face_folder"],
        "{why:?}"
    );
    assert!(
        why.values().all(|r| r.code == facecorpus::RejectCode::Read),
        "{why:?}"
    );
    assert!(
        why["face_broken"].message.contains("face_broken.txt"),
        "{:?}",
        why["face_broken"]
    );
    assert!(
        why["face_folder"].message.contains("not a file"),
        "{:?}",
        why["face_folder"]
    );
}

// ---------------------------------------------------------------------------
// Item 4: detect and register never overwrite their inputs.

#[test]
fn detect_and_register_refuse_an_output_that_is_one_of_their_inputs() {
    let dir = common::tempdir("safety-cli-out");
    let s = scans(&dir);
    let scan = s.join("face_000.txt");
    let lm = s.join("face_000.landmarks.json");
    let reference = s.join("reference.off");
    let ref_lm = s.join("reference.landmarks.json");
    let model = dir.join("model.json");
    std::fs::write(&model, "{}").unwrap();
    // The scan under another name: a hard link.
    let alias = dir.join("alias.txt");
    std::fs::hard_link(&scan, &alias).unwrap();
    let before = tree(&dir);
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let (scan_s, lm_s, ref_s, ref_lm_s, model_s) =
        (p(&scan), p(&lm), p(&reference), p(&ref_lm), p(&model));
    let dotted = format!("{}/./face_000.txt", s.display());
    let cases: Vec<Vec<&str>> = vec![
        vec!["detect", &scan_s, "--out", &scan_s],
        vec!["detect", &scan_s, "--out", &dotted],
        vec!["detect", &scan_s, "--out", alias.to_str().unwrap()],
        vec!["detect", &scan_s, "--out", "x.json", "--report", &scan_s],
        vec!["detect", &scan_s, "--model", &model_s, "--out", &model_s],
        vec!["register", &scan_s, "--reference", &ref_s, "--out", &scan_s],
        vec!["register", &scan_s, "--reference", &ref_s, "--out", &ref_s],
        vec![
            "register",
            &scan_s,
            "--reference",
            &ref_s,
            "--landmarks",
            &lm_s,
            "--out",
            "o.off",
            "--report",
            &lm_s,
        ],
        vec![
            "register",
            &scan_s,
            "--reference",
            &ref_s,
            "--out",
            "o.off",
            "--report",
            &ref_lm_s,
        ],
        vec![
            "register",
            &scan_s,
            "--reference",
            &ref_s,
            "--model",
            &model_s,
            "--out",
            "o.off",
            "--report",
            &model_s,
        ],
        vec![
            "register",
            &scan_s,
            "--reference",
            &ref_s,
            "--landmarks",
            &lm_s,
            "--out",
            alias.to_str().unwrap(),
        ],
    ];
    for args in &cases {
        let o = Command::new(exe())
            .args(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(
            stderr(&o).contains("is also an input"),
            "{args:?}: {}",
            stderr(&o)
        );
        assert_eq!(tree(&dir), before, "{args:?} wrote something");
    }
    // --out and --report naming one file.
    let o = Command::new(exe())
        .args(["detect", &scan_s, "--out", "x.json", "--report", "x.json"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--report"), "{}", stderr(&o));
    assert_eq!(tree(&dir), before);
}

// ---------------------------------------------------------------------------
// Item 14: versions and thread counts.

#[test]
fn release_versions_are_plain_semver_without_leading_zeros() {
    for (v, ok) in [
        ("1.2.3", true),
        ("0.1.0", true),
        ("10.20.30", true),
        ("01.2.3", false),
        ("1.02.3", false),
        ("1.2.03", false),
        ("1.2", false),
        ("1.2.3.4", false),
        ("1.2.3-rc.1", false),
        ("1.2.3+build", false),
        ("v1.2.3", false),
        ("", false),
    ] {
        assert_eq!(facecorpus::recipe::is_semver(v), ok, "{v}");
    }
    let dir = common::tempdir("safety-version");
    scans(&dir);
    let r = recipe(&dir, "");
    build(&r);
    let rs = r.to_str().unwrap();
    for v in ["01.2.3", "1.2.3-rc.1"] {
        let o = run(&["release", rs, "--version", v]);
        assert!(!o.status.success(), "{v} accepted");
        assert!(stderr(&o).contains(v), "{}", stderr(&o));
    }
    let o = run(&["release", rs, "--version", "1.2.3-rc.1"]);
    assert!(stderr(&o).contains("pre-release"), "{}", stderr(&o));
    assert!(!dir.join("out/releases/01.2.3").exists());
    let o = run(&["release", rs, "--version", "1.2.3"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn thread_counts_out_of_range_are_refused_at_once() {
    let dir = common::tempdir("safety-threads");
    let r = recipe(&dir, "");
    let rs = r.to_str().unwrap();
    for args in [
        vec![rs, "--threads", "100000"],
        vec![rs, "--threads", "0"],
        vec!["train", rs, "--threads", "5000"],
        vec!["eval", rs, "--threads", "5000"],
        vec!["detect", "scan.txt", "--out", "x.json", "--threads", "2000"],
        vec![
            "register",
            "scan.txt",
            "--reference",
            "r.off",
            "--out",
            "x.off",
            "--threads",
            "2000",
        ],
        vec!["synth", "--out", "s", "--threads", "2000"],
    ] {
        let o = run(&args);
        assert!(!o.status.success(), "{args:?}");
        assert!(stderr(&o).contains("1 to 1024"), "{args:?}: {}", stderr(&o));
    }
}

// ---------------------------------------------------------------------------
// Item 3: one build (or release) at a time per folder.

/// The pid of a process that has ended.
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

#[test]
fn a_second_build_is_refused_with_the_lock_holder_and_a_stale_lock_is_taken_over() {
    let dir = common::tempdir("safety-lock");
    scans(&dir);
    let r = recipe(&dir, "");
    build(&r);
    let out = dir.join("out");
    let before = corpus_bytes(&out);
    let lock = facecorpus::corpus::own::Lock::acquire(&out, "build").unwrap();
    let o = run(&[r.to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("in use")
            && err.contains(&format!("process {}", std::process::id()))
            && err.contains("since")
            && err.contains("`build`"),
        "{err}"
    );
    // train and release wait for it too.
    for args in [
        vec!["train", r.to_str().unwrap()],
        vec!["release", r.to_str().unwrap()],
    ] {
        let o = run(&args);
        assert!(!o.status.success(), "{args:?}");
        assert!(stderr(&o).contains("in use"), "{args:?}: {}", stderr(&o));
    }
    assert_eq!(corpus_bytes(&out), before);
    drop(lock);
    assert!(!out.join(".facecorpus.lock").exists());
    // A lock file left by a process that died is taken over, with a note.
    let pid = dead_pid();
    std::fs::write(
        out.join(".facecorpus.lock"),
        format!(
            "pid {pid}\nhost {}\nstarted 2026-01-01 00:00:00 UTC\ncommand build\n",
            std::fs::read_to_string("/proc/sys/kernel/hostname")
                .unwrap()
                .trim()
        ),
    )
    .unwrap();
    let s = build(&r);
    assert!(
        s.warnings.iter().any(|w| w.contains("took over")
            && w.contains(&format!("process {pid}"))
            && w.contains("no longer running")),
        "{:?}",
        s.warnings
    );
    assert!(!out.join(".facecorpus.lock").exists());
}

#[test]
fn a_second_release_into_one_releases_folder_is_refused() {
    let dir = common::tempdir("safety-release-lock");
    scans(&dir);
    let r = recipe(&dir, "");
    build(&r);
    let releases = dir.join("out/releases");
    let lock = facecorpus::corpus::own::Lock::acquire(&releases, "release").unwrap();
    let o = run(&["release", r.to_str().unwrap(), "--version", "1.0.0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("in use"), "{}", stderr(&o));
    assert!(!releases.join("1.0.0").exists());
    drop(lock);
    let o = run(&["release", r.to_str().unwrap(), "--version", "1.0.0"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

// ---------------------------------------------------------------------------
// Item 4: all-or-nothing publish.

#[test]
fn a_publish_that_fails_midway_leaves_the_previous_corpus_byte_identical() {
    let dir = common::tempdir("safety-publish");
    scans(&dir);
    build(&recipe(&dir, ""));
    let out = dir.join("out");
    let before = corpus_bytes(&out);
    let all_before = tree(&out);
    // A file of the user's named `features` where the new corpus needs a
    // folder: moving the feature tables in fails after the old corpus has
    // been moved aside and other new files moved in.
    std::fs::write(out.join("features"), "the user's\n").unwrap();
    let r = recipe(
        &dir,
        "[features]\nexport = true\n\n[register.icp]\niterations = 2\n",
    );
    let e = try_build(&r).unwrap_err().to_string();
    assert!(e.contains("previous corpus was kept"), "{e}");
    assert_eq!(corpus_bytes(&out), before);
    let mut after = tree(&out);
    after.remove("features");
    let all_before: BTreeMap<_, _> = all_before
        .into_iter()
        .filter(|(k, _)| !k.starts_with(".cache/") && !k.starts_with(".staging/"))
        .collect();
    after.retain(|k, _| !k.starts_with(".cache/") && !k.starts_with(".staging/"));
    assert_eq!(after, all_before);
    assert!(!out.join(".previous").exists() && !out.join(".publish.json").exists());
    // Moved away, the build publishes.
    std::fs::remove_file(out.join("features")).unwrap();
    build(&r);
    assert_ne!(corpus_bytes(&out), before);
    assert!(out.join("features/face_000.parquet").is_file());
}

// ---------------------------------------------------------------------------
// Item 13: leftovers of unfinished writes.

#[test]
fn temporary_files_of_unfinished_cache_writes_are_removed() {
    let dir = common::tempdir("safety-tmp");
    scans(&dir);
    let r = recipe(&dir, "");
    build(&r);
    let reg = dir.join("out/.cache/register");
    let pid = dead_pid();
    // One of a dead process, one older than the build (pid 1 lives).
    let dead = reg.join(format!(".0123abcd.bin.tmp{pid}"));
    let old = reg.join(".4567ef.bin.tmp1");
    let keep = reg.join("notes.txt");
    for p in [&dead, &old, &keep] {
        std::fs::write(p, "x").unwrap();
    }
    let s = build(&r);
    assert!(!dead.exists() && !old.exists());
    assert!(keep.exists());
    assert!(
        s.warnings.iter().any(|w| w.contains("removed 2 temporary")),
        "{:?}",
        s.warnings
    );
}
