//! Releases end to end: the (reduced) demo corpus released with its card,
//! figures and a manifest that `verify` accepts; a published version is
//! refused a second time; a flipped byte, a missing and an extra file are
//! named by `verify`; a second release after new scans lists exactly the
//! added faces; a stale corpus is refused. `score` on the released demo:
//! the corpus's own faces score zero, a shift scores the shift, the same
//! bytes whatever the thread count, and each bad submission its message.

use crate::common;

use facecorpus::pipeline::{self, BuildOptions};
use facecorpus::recipe::Plan;
use facecorpus::release::{self, figures};
use facecorpus::synth::{self, SynthOptions};
use std::path::{Path, PathBuf};

fn build(recipe: &Path) -> Plan {
    let plan = Plan::load(recipe).unwrap();
    let s = pipeline::build(
        &plan,
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(s.rejected.is_empty(), "{:?}", s.rejected);
    plan
}

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_build-corpus")
}

fn run(args: &[&str]) -> std::process::Output {
    std::process::Command::new(exe())
        .args(args)
        .output()
        .unwrap()
}

/// The demo recipe, reduced to 6 faces of about 12,000 vertices and a
/// 4,000-vertex reference so that the test stays quick.
fn reduced_demo(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir.join("recipes")).unwrap();
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/demo.toml"))
            .unwrap();
    let reduced = text
        .replace("faces = 24", "faces = 6")
        .replace("scan_vertices = 65000", "scan_vertices = 12000")
        .replace("reference_vertices = 30000", "reference_vertices = 4000");
    assert_ne!(reduced, text, "the demo recipe's synth keys changed");
    let r = dir.join("recipes/demo.toml");
    std::fs::write(&r, reduced).unwrap();
    r
}

fn small() -> SynthOptions {
    SynthOptions {
        faces: 4,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 5,
        ..Default::default()
    }
}

/// A folder-mode recipe over `<dir>/scans` (the synthetic reference there).
fn folder_recipe(dir: &Path) -> PathBuf {
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        "[corpus]\nname = \"t\"\nversion = \"0.1.0\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\ntruth = \"{stem}.truth.off\"\n\n[reference]\nmesh = \"scans/reference.off\"\n",
    )
    .unwrap();
    r
}

/// Writes synthetic face `k` of `opts` into `dir` as the generator does.
fn write_face(dir: &Path, k: usize, opts: &SynthOptions) {
    let f = synth::generate_face(k, opts).unwrap();
    synth::write_face(dir, &synth::face_name(k), &f).unwrap();
}

/// Decodes a PNG, checks its size and that it is not blank: its luminance
/// varies and a real share of it is not background white.
fn check_figure(path: &Path, width: u32, height: u32) -> image::RgbImage {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), (width, height), "{}", path.display());
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64)
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let var = lum.iter().map(|l| (l - mean) * (l - mean)).sum::<f64>() / lum.len() as f64;
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count() as f64 / lum.len() as f64;
    assert!(
        var > 100.0,
        "{}: luminance variance {var:.1}",
        path.display()
    );
    // The demo's landmark-error figure (axes, 16 labels, thin boxes) inks
    // 2.7 %; the bound only refuses a near-blank canvas.
    assert!(
        inked > 0.015,
        "{}: only {:.1} % drawn",
        path.display(),
        inked * 100.0
    );
    img
}

#[test]
fn releasing_the_demo_corpus_gives_card_figures_and_a_manifest_verify_accepts() {
    let dir = common::tempdir("release-demo");
    let recipe = reduced_demo(&dir);
    let plan = build(&recipe);
    let s = release::release(&plan, None).unwrap();
    let rel = dir.join("demo-corpus/releases/0.1.0");
    assert_eq!(s.dir, plan.releases.join("0.1.0"));
    assert_eq!((s.version.as_str(), s.previous.as_deref()), ("0.1.0", None));
    assert!(rel.join("README.md").is_file());
    assert!(
        s.warnings.iter().any(|w| w.contains("licence")),
        "{:?}",
        s.warnings
    );

    // Figures: exact sizes, not blank; the distance map is in colour.
    let expected = [
        ("figures/average_face.png", 1200, 680),
        ("figures/regions.png", 1200, 680),
        ("figures/distance_map.png", 1320, 680),
        ("figures/landmark_error.png", 1000, 720),
        ("figures/icp_distance.png", 1000, 620),
        ("figures/icp_truth_error.png", 1000, 620),
        ("figures/timings.png", 1400, 640),
        ("figures/model_modes.png", 1320, 900),
        ("figures/model_quality.png", 1320, 470),
    ];
    let mut listed = s.figures.clone();
    listed.sort();
    let mut names: Vec<String> = expected.iter().map(|e| e.0.to_string()).collect();
    names.sort();
    assert_eq!(listed, names);
    for (f, w, h) in expected {
        check_figure(&rel.join(f), w, h);
    }
    assert_eq!(
        (figures::DISTANCE_MAP.width, figures::DISTANCE_MAP.height),
        (1320, 680)
    );
    let map = check_figure(&rel.join("figures/distance_map.png"), 1320, 680);
    let coloured = map
        .pixels()
        .filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 60)
        .count();
    assert!(
        coloured > 20_000,
        "distance map has {coloured} coloured pixels"
    );
    let face = check_figure(&rel.join("figures/average_face.png"), 1200, 680);
    assert_ne!(
        face.get_pixel(300, 340).0,
        [255, 255, 255],
        "no face drawn in the front view"
    );

    // The card: Hub front matter whose data files exist, and the sections.
    let card = std::fs::read_to_string(rel.join("README.md")).unwrap();
    assert!(card.starts_with("---\n"));
    let fm = card[4..].split("\n---\n").next().unwrap();
    for key in [
        "license: \"unknown\"",
        "pretty_name: \"facecorpus-demo\"",
        "size_categories:\n- \"n<1K\"",
        "task_categories:",
        "- \"synthetic\"",
        "- config_name: shapes",
    ] {
        assert!(fm.contains(key), "front matter lacks {key}:\n{fm}");
    }
    let paths: Vec<&str> = fm
        .lines()
        .filter_map(|l| l.trim().strip_prefix("path: "))
        .map(|p| p.trim_matches('"'))
        .collect();
    assert_eq!(paths.len(), 8, "4 tables x 2 splits: {paths:?}");
    for p in &paths {
        assert!(rel.join(p).is_file(), "{p}");
    }
    for section in [
        "## How it was made",
        "## Sources and licences",
        "## Subjects and consent",
        "## Splits and counts",
        "## Landmark accuracy",
        "## Registration distance",
        "## Timing",
        "## Rejected scans",
        "## Known limitations",
        "## How to load it",
        "## How to cite",
    ] {
        assert!(card.contains(section), "card lacks {section}");
    }
    assert!(card.contains("**The faces are synthetic.**") && card.contains("no real subjects"));
    assert!(card.contains("Face geometry is biometric data"));
    // The demo detects its landmarks: the card carries the accuracy table.
    assert!(card.contains("### Landmark detection accuracy"));
    assert!(
        card.contains("| pronasal | test |"),
        "the accuracy table is missing"
    );
    assert!(card.contains("Correspondence error against dense ground truth"));
    let reference = facecorpus::io::read_mesh(
        &dir.join("demo-corpus/synth/reference.off"),
        None,
        &Default::default(),
    )
    .unwrap();
    assert!(
        card.contains(&format!(
            "`reference.off`, {} vertices",
            reference.n_vertices()
        )),
        "the card does not give the reference's vertex count"
    );
    for lm in facecorpus::LandmarkName::ALL {
        assert!(
            card.contains(&format!("| {} | 6 |", lm.as_str())),
            "no error row for {}",
            lm.as_str()
        );
    }
    // The shape model: its section with a quality table, and its files
    // in the frozen corpus.
    let (info, _) = release::read::model(&rel.join("corpus")).unwrap().unwrap();
    assert!(
        card.contains("## Shape model")
            && card.contains(&format!(
                "principal-component shape model of the {} registered train faces",
                info.train_faces.len()
            ))
            && card.contains(
                "| components | variance explained | generalisation (mm) | specificity (mm) |"
            ),
        "no shape model section"
    );
    for name in release::card::PLACEHOLDERS {
        assert!(
            !card.contains(&format!("{{{{{name}}}}}")),
            "{name} left unfilled"
        );
    }
    let cr: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rel.join("croissant.json")).unwrap())
            .unwrap();
    assert_eq!(cr["conformsTo"], "http://mlcommons.org/croissant/1.0");
    assert_eq!(cr["recordSet"].as_array().unwrap().len(), 4);

    // The manifest: every file, verified; the corpus manifest's hash.
    let m = release::read_release_manifest(&rel).unwrap();
    assert_eq!(
        (m.version.as_str(), m.previous_version.clone()),
        ("0.1.0", None)
    );
    let cm = std::fs::read(rel.join("corpus/manifest.json")).unwrap();
    assert_eq!(
        m.corpus_manifest_blake3,
        blake3::hash(&cm).to_hex().as_str()
    );
    assert_eq!(m.files.len(), s.files);
    for f in [
        "corpus/timings.parquet",
        "corpus/build.json",
        "corpus/meshes/face_005.off",
        "README.md",
        "recipe.toml",
    ] {
        assert!(
            m.files.iter().any(|e| e.path == f),
            "{f} not in the manifest"
        );
    }
    let r = release::verify(&rel).unwrap();
    assert!(r.ok(), "{r:?}");
    assert_eq!(r.files, m.files.len());
    let o = run(&["verify", rel.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // The same version again is refused, by the library and the command;
    // so is a lower one; nothing half-made is left.
    let e = release::release(&plan, None).unwrap_err().to_string();
    assert!(
        e.contains("already exists") && e.contains("immutable"),
        "{e}"
    );
    let o = run(&["release", recipe.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("already exists"));
    let e = release::release(&plan, Some("0.0.9"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("not above the latest release 0.1.0"), "{e}");
    let e = release::release(&plan, Some("1.0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("X.Y.Z"), "{e}");
    let left: Vec<_> = std::fs::read_dir(&plan.releases)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, vec!["0.1.0".to_string()]);
    assert!(release::verify(&rel).unwrap().ok());

    // The same corpus released again under a new version: nothing changed,
    // and the figures and split tables are the same bytes.
    let s2 = release::release(&plan, Some("0.1.1")).unwrap();
    assert!(s2.changelog.is_empty(), "{:?}", s2.changelog);
    assert_eq!(s2.previous.as_deref(), Some("0.1.0"));
    let m2 = release::read_release_manifest(&s2.dir).unwrap();
    let hash = |m: &release::ReleaseManifest, p: &str| {
        m.files
            .iter()
            .find(|f| f.path == p)
            .map(|f| f.blake3.clone())
    };
    for (f, _, _) in expected {
        assert_eq!(hash(&m, f), hash(&m2, f), "{f} differs between releases");
    }
    assert_eq!(
        hash(&m, "data/shapes/test.parquet"),
        hash(&m2, "data/shapes/test.parquet")
    );
}

#[test]
fn verify_names_a_flipped_byte_a_missing_and_an_extra_file() {
    let dir = common::tempdir("release-verify");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let recipe = folder_recipe(&dir);
    std::fs::write(
        dir.join("recipe.release.toml"),
        "license = \"cc-by-4.0\"\nauthors = [\"Test Author\"]\n\n[[source]]\nname = \"Test scans\"\nlicense = \"cc-by-4.0\"\nsubjects = \"four synthetic test faces\"\nconsent = \"none needed\"\n",
    )
    .unwrap();
    let plan = build(&recipe);

    // A corpus file changed after the build: the release is refused, names
    // the file, and leaves nothing behind.
    let faces = dir.join("out/faces.parquet");
    let good = std::fs::read(&faces).unwrap();
    let mut bad = good.clone();
    bad[good.len() / 2] ^= 0x40;
    std::fs::write(&faces, &bad).unwrap();
    let e = release::release(&plan, None).unwrap_err().to_string();
    assert!(
        e.contains("faces.parquet") && e.contains("changed since the corpus was built"),
        "{e}"
    );
    let left = std::fs::read_dir(&plan.releases)
        .map(|d| d.count())
        .unwrap_or(0);
    assert_eq!(
        left,
        0,
        "a failed release left something in {}",
        plan.releases.display()
    );
    std::fs::write(&faces, &good).unwrap();

    let s = release::release(&plan, None).unwrap();
    let rel = s.dir.clone();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let card = std::fs::read_to_string(rel.join("README.md")).unwrap();
    assert!(card.contains("license: \"cc-by-4.0\"") && card.contains("| Test scans | cc-by-4.0 |"));
    assert!(card.contains("Test Author") && card.contains("four synthetic test faces"));
    assert!(!card.contains("**The faces are synthetic.**"));
    assert!(rel.join("release.toml").is_file());
    assert!(release::verify(&rel).unwrap().ok());

    let target = "corpus/meshes/face_001.off";
    let p = rel.join(target);
    let orig = std::fs::read(&p).unwrap();
    let mut flipped = orig.clone();
    flipped[orig.len() / 3] ^= 0x01;
    std::fs::write(&p, &flipped).unwrap();
    let r = release::verify(&rel).unwrap();
    assert!(!r.ok());
    assert_eq!(r.changed.len(), 1, "{r:?}");
    assert_eq!(r.changed[0].path, target);
    assert_eq!(r.changed[0].size, r.changed[0].expected_size);
    assert_ne!(r.changed[0].blake3, r.changed[0].expected_blake3);
    assert!(r.missing.is_empty() && r.extra.is_empty());
    let o = run(&["verify", rel.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("changed: {target}")), "{err}");
    std::fs::write(&p, &orig).unwrap();
    assert!(release::verify(&rel).unwrap().ok());

    std::fs::remove_file(rel.join("figures/timings.png")).unwrap();
    std::fs::write(rel.join("data/notes.txt"), b"x").unwrap();
    let r = release::verify(&rel).unwrap();
    assert_eq!(r.missing, vec!["figures/timings.png".to_string()]);
    assert_eq!(r.extra, vec!["data/notes.txt".to_string()]);
    assert!(r.changed.is_empty());
    let o = run(&["verify", rel.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("missing: figures/timings.png") && err.contains("extra: data/notes.txt"),
        "{err}"
    );
}

/// Rewrites the release manifest in `rel` through `edit`, and its sidecar
/// hash too when `reseal` (what someone covering their tracks would do).
fn edit_manifest(rel: &Path, reseal: bool, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = rel.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut m);
    let text = format!("{}\n", serde_json::to_string_pretty(&m).unwrap());
    std::fs::write(&p, &text).unwrap();
    if reseal {
        let h = blake3::hash(text.as_bytes()).to_hex().to_string();
        std::fs::write(rel.join(release::MANIFEST_HASH_FILE), format!("{h}\n")).unwrap();
    }
}

/// The release folder's files as they were, to put back after each case.
fn snapshot(rel: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    walk(rel)
        .into_iter()
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect()
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if std::fs::symlink_metadata(&p).unwrap().is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn restore(rel: &Path, snap: &[(PathBuf, Vec<u8>)]) {
    for p in walk(rel) {
        std::fs::remove_file(p).unwrap();
    }
    for (p, b) in snap {
        std::fs::write(p, b).unwrap();
    }
}

fn problems(rel: &Path) -> Vec<String> {
    let r = release::verify(rel).unwrap();
    assert!(!r.ok());
    r.problems
}

#[test]
fn verify_checks_the_manifest_itself_its_fields_duplicates_and_symlinks() {
    let dir = common::tempdir("release-verify-manifest");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let plan = build(&folder_recipe(&dir));
    let s = release::release(&plan, None).unwrap();
    let rel = s.dir.clone();
    let text = std::fs::read(rel.join("manifest.json")).unwrap();
    assert_eq!(s.manifest_blake3, blake3::hash(&text).to_hex().to_string());
    let r = release::verify(&rel).unwrap();
    assert!(r.ok(), "{r:?}");
    assert_eq!(r.manifest_blake3, s.manifest_blake3);
    let snap = snapshot(&rel);

    // An edited field of the manifest itself: the sidecar hash no longer
    // matches, and the field contradicts the frozen corpus.
    edit_manifest(&rel, false, |m| m["faces_ok"] = 40.into());
    let p = problems(&rel);
    assert!(
        p.iter()
            .any(|x| x.contains("changed after the release was made")),
        "{p:?}"
    );
    assert!(
        p.iter()
            .any(|x| x.contains("faces_ok in manifest.json is 40")),
        "{p:?}"
    );
    // Resealed, the contradiction is still found.
    edit_manifest(&rel, true, |m| m["faces_ok"] = 40.into());
    let p = problems(&rel);
    assert_eq!(p.len(), 1, "{p:?}");
    assert!(p[0].contains("faces_ok"), "{p:?}");
    restore(&rel, &snap);
    edit_manifest(&rel, true, |m| m["version"] = "0.9.0".into());
    let p = problems(&rel);
    assert!(
        p.iter().any(|x| x.contains("the release folder is 0.1.0")),
        "{p:?}"
    );
    restore(&rel, &snap);
    edit_manifest(&rel, true, |m| m["corpus_manifest_blake3"] = "00".into());
    let p = problems(&rel);
    assert!(
        p.iter().any(|x| x.contains("corpus_manifest_blake3")),
        "{p:?}"
    );
    restore(&rel, &snap);

    // A corpus file deleted together with its manifest entry.
    let gone = "corpus/meshes/face_002.off";
    std::fs::remove_file(rel.join(gone)).unwrap();
    edit_manifest(&rel, true, |m| {
        m["files"]
            .as_array_mut()
            .unwrap()
            .retain(|f| f["path"] != gone)
    });
    let r = release::verify(&rel).unwrap();
    assert!(r.missing.is_empty() && r.changed.is_empty() && r.extra.is_empty());
    assert!(
        r.problems
            .iter()
            .any(|x| x.contains(gone) && x.contains("not in manifest.json")),
        "{:?}",
        r.problems
    );
    restore(&rel, &snap);
    // A card figure deleted together with its entry.
    let fig = "figures/timings.png";
    std::fs::remove_file(rel.join(fig)).unwrap();
    edit_manifest(&rel, true, |m| {
        m["files"]
            .as_array_mut()
            .unwrap()
            .retain(|f| f["path"] != fig)
    });
    let p = problems(&rel);
    assert!(
        p.iter().any(|x| x.contains(fig) && x.contains("data card")),
        "{p:?}"
    );
    restore(&rel, &snap);

    // A duplicated entry.
    edit_manifest(&rel, true, |m| {
        let files = m["files"].as_array_mut().unwrap();
        let first = files[0].clone();
        files.insert(1, first);
    });
    let p = problems(&rel);
    assert!(p.iter().any(|x| x.contains("listed twice")), "{p:?}");
    restore(&rel, &snap);

    // A listed file replaced by a symbolic link to a file outside the
    // release with the same bytes, and a stray link.
    #[cfg(unix)]
    {
        let target = "corpus/reference.off";
        let outside = dir.join("outside.off");
        std::fs::copy(rel.join(target), &outside).unwrap();
        std::fs::remove_file(rel.join(target)).unwrap();
        std::os::unix::fs::symlink(&outside, rel.join(target)).unwrap();
        std::os::unix::fs::symlink(&outside, rel.join("figures/extra.png")).unwrap();
        let p = problems(&rel);
        assert!(
            p.iter()
                .any(|x| x.starts_with(target) && x.contains("symbolic link")),
            "{p:?}"
        );
        assert!(
            p.iter().any(|x| x.starts_with("figures/extra.png")),
            "{p:?}"
        );
        restore(&rel, &snap);
    }
    assert!(release::verify(&rel).unwrap().ok());

    // The sidecar deleted: the manifest cannot be checked, which is said.
    std::fs::remove_file(rel.join(release::MANIFEST_HASH_FILE)).unwrap();
    let p = problems(&rel);
    assert!(p.iter().any(|x| x.contains("is missing")), "{p:?}");
    restore(&rel, &snap);

    // The command line checks a published hash.
    let rs = rel.to_str().unwrap();
    let o = run(&["verify", rs, "--manifest-blake3", &s.manifest_blake3]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&s.manifest_blake3));
    let o = run(&["verify", rs, "--manifest-blake3", &"0".repeat(64)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not the 0000") && err.contains("--manifest-blake3"),
        "{err}"
    );

    // A second release records the first one's manifest; the first one
    // changed afterwards (resealed) is caught from the second.
    let s2 = release::release(&plan, Some("0.2.0")).unwrap();
    let m2 = release::read_release_manifest(&s2.dir).unwrap();
    assert_eq!(
        m2.previous_manifest_blake3.as_deref(),
        Some(s.manifest_blake3.as_str())
    );
    assert!(release::verify(&s2.dir).unwrap().ok());
    edit_manifest(&rel, true, |m| m["tool_version"] = "9.9.9".into());
    assert!(
        release::verify(&rel).unwrap().ok(),
        "resealed: the first alone looks fine"
    );
    let p = problems(&s2.dir);
    assert!(
        p.iter().any(|x| x.contains("previous release 0.1.0")),
        "{p:?}"
    );
}

#[test]
fn a_second_release_after_adding_scans_lists_exactly_the_added_faces() {
    let dir = common::tempdir("release-grow");
    let scans = dir.join("scans");
    let opts = small();
    synth::write_dataset(&scans, &opts).unwrap();
    let recipe = folder_recipe(&dir);
    let plan = build(&recipe);
    let first = release::release(&plan, None).unwrap();
    assert_eq!(first.changelog.added.len(), 4);
    assert_eq!(first.changelog.previous, None);

    for k in [4, 5] {
        write_face(
            &scans,
            k,
            &SynthOptions {
                faces: 6,
                ..opts.clone()
            },
        );
    }
    let plan = build(&recipe);
    let s = release::release(&plan, Some("0.2.0")).unwrap();
    assert_eq!(s.previous.as_deref(), Some("0.1.0"));
    let log = &s.changelog;
    assert_eq!(
        log.added,
        vec!["face_004".to_string(), "face_005".to_string()]
    );
    assert!(log.removed.is_empty(), "{:?}", log.removed);
    assert!(log.changed_source.is_empty(), "{:?}", log.changed_source);
    assert!(
        log.changed_registration.is_empty(),
        "{:?}",
        log.changed_registration
    );
    assert!(log.status_changed.is_empty() && log.split_changed.is_empty());
    assert!(!log.recipe_changed && log.parameters_changed.is_empty());
    let d = log
        .average_displacement
        .expect("the average faces are comparable");
    assert!(
        d.max_mm > 0.0 && d.mean_mm > 0.0 && d.mean_mm <= d.max_mm,
        "{d:?}"
    );

    let rel = dir.join("out/releases/0.2.0");
    let m = release::read_release_manifest(&rel).unwrap();
    assert_eq!(m.previous_version.as_deref(), Some("0.1.0"));
    let json: release::changelog::Changelog =
        serde_json::from_str(&std::fs::read_to_string(rel.join("changelog.json")).unwrap())
            .unwrap();
    assert_eq!(&json, log);
    let md = std::fs::read_to_string(rel.join("CHANGELOG.md")).unwrap();
    assert!(
        md.contains("### Added (2)\n\n- `face_004`\n- `face_005`\n"),
        "{md}"
    );
    assert!(md.contains("### Removed (0)"));
    assert!(release::verify(&rel).unwrap().ok());
    // The first release is untouched.
    assert!(release::verify(&first.dir).unwrap().ok());

    // A recipe edited after the build: the corpus is stale, so refused.
    let text = std::fs::read_to_string(&recipe).unwrap();
    std::fs::write(&recipe, text + "\n[register.icp]\niterations = 3\n").unwrap();
    let e = release::release(&Plan::load(&recipe).unwrap(), Some("0.3.0"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("another version of the recipe") && e.contains("build"),
        "{e}"
    );
    // Rebuilt, the release lists the parameter and the re-registered faces.
    let plan = build(&recipe);
    let s = release::release(&plan, Some("0.3.0")).unwrap();
    let keys: Vec<&str> = s
        .changelog
        .parameters_changed
        .iter()
        .map(|p| p.key.as_str())
        .collect();
    assert_eq!(keys, ["register.icp.iterations"]);
    assert!(s.changelog.recipe_changed && s.changelog.added.is_empty());
    assert_eq!(s.changelog.changed_registration.len(), 6);
}

/// The reduced demo, built and released once for the scoring tests:
/// (the temporary folder, the corpus folder, the release folder).
fn scored_demo() -> &'static (common::TempDir, PathBuf, PathBuf) {
    static DEMO: std::sync::OnceLock<(common::TempDir, PathBuf, PathBuf)> =
        std::sync::OnceLock::new();
    DEMO.get_or_init(|| {
        let dir = common::tempdir("score-demo");
        let recipe = reduced_demo(&dir);
        let plan = build(&recipe);
        release::release(&plan, None).unwrap();
        let corpus = dir.join("demo-corpus");
        let rel = corpus.join("releases/0.1.0");
        (dir, corpus, rel)
    })
}

/// The test faces of a corpus folder.
fn test_faces(corpus: &Path) -> Vec<String> {
    common::read_faces_str(corpus, "split")
        .into_iter()
        .filter(|(_, s)| s.as_deref() == Some("test"))
        .map(|(f, _)| f)
        .collect()
}

/// A submission folder `name` with every test face's registered mesh,
/// moved by `shift` and scaled by `scale` about the origin, plus its
/// landmark file (the corpus's file landmarks, moved the same way).
fn submission(name: &str, corpus: &Path, shift: [f64; 3], scale: f64) -> PathBuf {
    let sub = scored_demo().0.join(name);
    std::fs::create_dir_all(&sub).unwrap();
    for face in test_faces(corpus) {
        let m = facecorpus::io::read_mesh(
            &corpus.join(format!("meshes/{face}.off")),
            None,
            &Default::default(),
        )
        .unwrap();
        let moved = |p: [f64; 3]| [0, 1, 2].map(|k| p[k] * scale + shift[k]);
        let out = facecorpus::Mesh::new(
            m.positions.iter().map(|p| moved(*p)).collect(),
            m.triangles.clone(),
        );
        facecorpus::io::write_mesh(&sub.join(format!("{face}.off")), &out).unwrap();
        let lm =
            facecorpus::io::landmarks::read(&corpus.join(format!("synth/{face}.landmarks.json")))
                .unwrap();
        facecorpus::io::landmarks::write(
            &sub.join(format!("{face}.landmarks.json")),
            lm.units,
            &lm.landmarks.map(moved),
        )
        .unwrap();
    }
    sub
}

fn score_args(target: &Path, sub: &Path, task: &str, extra: &[&str]) -> std::process::Output {
    let mut a = vec![
        "score".to_string(),
        target.display().to_string(),
        "--submission".into(),
        sub.display().to_string(),
        "--task".into(),
        task.into(),
    ];
    a.extend(extra.iter().map(|s| s.to_string()));
    std::process::Command::new(exe()).args(&a).output().unwrap()
}

fn score_json(target: &Path, sub: &Path, task: &str, extra: &[&str]) -> serde_json::Value {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let out = scored_demo().0.join(format!("score-{k}.json"));
    let mut e: Vec<&str> = extra.to_vec();
    let o = out.display().to_string();
    e.extend(["--json", o.as_str()]);
    let r = score_args(target, sub, task, &e);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap()
}

fn f(v: &serde_json::Value, path: &[&str]) -> f64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_f64().unwrap_or_else(|| panic!("{path:?} in {v}"))
}

#[test]
fn a_submission_equal_to_the_corpus_scores_zero_and_a_shift_scores_the_shift() {
    let (_, corpus, rel) = scored_demo();
    let n_test = test_faces(corpus).len();
    assert!(n_test >= 1, "the reduced demo has no test face");
    let same = submission("same", corpus, [0.0; 3], 1.0);
    for task in ["correspondence", "landmarks", "reconstruction"] {
        let s = score_json(rel, &same, task, &[]);
        assert_eq!(s["target"]["kind"], "release");
        assert_eq!(s["faces"].as_array().unwrap().len(), n_test, "{task}");
        assert!(
            f(&s, &["overall", "max_mm"]) < 1e-3,
            "{task}: {}",
            s["overall"]
        );
        assert_eq!(f(&s, &["overall", "within_1mm"]), 1.0, "{task}");
    }
    // The release's own manifest is named, and the corpus folder scores the
    // same distances under its own manifest.
    let m = std::fs::read(rel.join("manifest.json")).unwrap();
    let s = score_json(rel, &same, "correspondence", &[]);
    assert_eq!(
        s["target"]["manifest_blake3"],
        blake3::hash(&m).to_hex().to_string()
    );
    let c = score_json(corpus, &same, "correspondence", &[]);
    assert_eq!(c["target"]["kind"], "corpus");
    assert_eq!(c["overall"], s["overall"]);
    // Every region of the reference is scored, and they add up.
    let regions = s["regions"].as_array().unwrap();
    assert!(regions.len() >= 6, "{regions:?}");
    let n: f64 = regions.iter().map(|r| f(r, &["errors", "n"])).sum();
    assert_eq!(n, f(&s, &["overall", "n"]));

    // A shift of 3 mm: every vertex and landmark 3 mm off; the
    // reconstruction, aligned on its landmarks, not off at all.
    let shifted = submission("shifted", corpus, [1.0, 2.0, 2.0], 1.0);
    let s = score_json(rel, &shifted, "correspondence", &[]);
    for k in ["mean_mm", "median_mm", "max_mm"] {
        assert!(
            (f(&s, &["overall", k]) - 3.0).abs() < 1e-3,
            "{k}: {}",
            s["overall"]
        );
    }
    assert_eq!(f(&s, &["overall", "within_2mm"]), 0.0);
    assert_eq!(f(&s, &["overall", "within_5mm"]), 1.0);
    let s = score_json(rel, &shifted, "landmarks", &[]);
    for l in s["landmarks"].as_array().unwrap() {
        assert!((f(l, &["mean_mm"]) - 3.0).abs() < 1e-6, "{l}");
        assert_eq!(f(l, &["missing"]), 0.0);
    }
    let s = score_json(rel, &shifted, "reconstruction", &[]);
    assert!(f(&s, &["overall", "max_mm"]) < 1e-3, "{}", s["overall"]);
    assert_eq!(s["alignment"], "similarity");

    // Against the dense truth instead of the corpus: the corpus's own faces
    // then score what the release's `dense truth` baseline scored.
    let truth = scored_demo().0.join("truth");
    std::fs::create_dir_all(&truth).unwrap();
    for face in test_faces(corpus) {
        std::fs::copy(
            corpus.join(format!("synth/{face}.truth.off")),
            truth.join(format!("{face}.off")),
        )
        .unwrap();
    }
    let t = truth.display().to_string();
    let s = score_json(rel, &same, "correspondence", &["--truth", &t]);
    assert_eq!(s["against"], "truth");
    let b: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rel.join("benchmark/baselines.json")).unwrap())
            .unwrap();
    let dense = b["baselines"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["name"] == "dense truth")
        .unwrap();
    for k in ["n", "mean_mm", "max_mm", "within_2mm"] {
        let (a, d) = (f(&s, &["overall", k]), f(dense, &["score", "overall", k]));
        assert!(
            (a - d).abs() < 1e-6,
            "{k}: {a} against the truth, {d} in the baseline"
        );
    }
    assert!(f(&s, &["overall", "mean_mm"]) > 0.1);
    let r = score_args(rel, &same, "landmarks", &["--truth", &t]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("correspondence task only"));

    // Scaled by 1.1: the similarity alignment undoes it, the rigid one not.
    let scaled = submission("scaled", corpus, [0.0; 3], 1.1);
    let sim = score_json(rel, &scaled, "reconstruction", &[]);
    assert!(f(&sim, &["overall", "max_mm"]) < 1e-3, "{}", sim["overall"]);
    let rigid = score_json(rel, &scaled, "reconstruction", &["--alignment", "rigid"]);
    assert!(
        f(&rigid, &["overall", "mean_mm"]) > 1.0,
        "{}",
        rigid["overall"]
    );
}

#[test]
fn a_score_is_the_same_bytes_whatever_the_thread_count() {
    let (dir, corpus, rel) = scored_demo();
    let sub = submission("threads", corpus, [0.5, -0.25, 0.125], 1.0);
    let mut outs = Vec::new();
    for threads in ["1", "2", "3"] {
        for task in ["correspondence", "reconstruction"] {
            let (j, m) = (
                dir.join(format!("t{threads}-{task}.json")),
                dir.join(format!("t{threads}-{task}.md")),
            );
            let r = std::process::Command::new(exe())
                .env("RAYON_NUM_THREADS", threads)
                .args(["score", &rel.display().to_string(), "--submission"])
                .arg(&sub)
                .args(["--task", task, "--json"])
                .arg(&j)
                .arg("--markdown")
                .arg(&m)
                .output()
                .unwrap();
            assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
            assert_eq!(
                String::from_utf8_lossy(&r.stdout),
                std::fs::read_to_string(&m).unwrap()
            );
            outs.push((task, std::fs::read(&j).unwrap(), std::fs::read(&m).unwrap()));
        }
    }
    for o in &outs[2..] {
        let first = outs.iter().find(|x| x.0 == o.0).unwrap();
        assert_eq!((&first.1, &first.2), (&o.1, &o.2), "{}", o.0);
    }
}

#[test]
fn each_bad_submission_is_refused_with_its_message() {
    let (dir, corpus, rel) = scored_demo();
    let faces = test_faces(corpus);
    let err = |sub: &Path, task: &str, extra: &[&str]| {
        let r = score_args(rel, sub, task, extra);
        assert!(
            !r.status.success(),
            "{task} on {} was accepted",
            sub.display()
        );
        String::from_utf8_lossy(&r.stderr).to_string()
    };

    // A face missing: named, with the file expected.
    let missing = submission("missing", corpus, [0.0; 3], 1.0);
    std::fs::remove_file(missing.join(format!("{}.off", faces[0]))).unwrap();
    let e = err(&missing, "correspondence", &[]);
    assert!(
        e.contains(&format!("{}.off (or .obj, .ply, .stl)", faces[0])),
        "{e}"
    );
    std::fs::remove_file(missing.join(format!("{}.landmarks.json", faces[0]))).unwrap();
    let e = err(&missing, "landmarks", &[]);
    assert!(e.contains(&format!("{}.landmarks.json", faces[0])), "{e}");

    // A mesh of another topology for the correspondence task.
    let wrong = submission("wrong-count", corpus, [0.0; 3], 1.0);
    let p = wrong.join(format!("{}.off", faces[0]));
    let m = facecorpus::io::read_mesh(&p, None, &Default::default()).unwrap();
    let n = m.n_vertices();
    let cut = facecorpus::Mesh::new(
        m.positions[..n - 1].to_vec(),
        m.triangles
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&v| (v as usize) < n - 1))
            .collect(),
    );
    facecorpus::io::write_mesh(&p, &cut).unwrap();
    let e = err(&wrong, "correspondence", &[]);
    assert!(
        e.contains(&format!("has {} vertices, the reference {n}", n - 1)),
        "{e}"
    );

    // Metres instead of millimetres.
    let metres = submission("metres", corpus, [0.0; 3], 0.001);
    let e = err(&metres, "correspondence", &[]);
    assert!(e.contains("it looks like metres"), "{e}");
    let e = err(&metres, "reconstruction", &["--alignment", "rigid"]);
    assert!(e.contains("it looks like metres"), "{e}");

    // Too few landmarks to align a reconstruction.
    let few = submission("few", corpus, [0.0; 3], 1.0);
    let lp = few.join(format!("{}.landmarks.json", faces[0]));
    let lm = facecorpus::io::landmarks::read(&lp).unwrap();
    let mut two = facecorpus::Landmarks::new();
    for (k, v) in lm.landmarks.0.iter().take(2) {
        two.insert(*k, *v);
    }
    facecorpus::io::landmarks::write(&lp, lm.units, &two).unwrap();
    let e = err(&few, "reconstruction", &[]);
    assert!(
        e.contains("shares 2 landmarks") && e.contains("at least 3"),
        "{e}"
    );

    // Not a folder, not a corpus, unknown task and split.
    let e = err(&lp, "correspondence", &[]);
    assert!(e.contains("not a folder"), "{e}");
    let r = score_args(dir, &few, "correspondence", &[]);
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && e.contains("no manifest.json here"),
        "{e}"
    );
    let e = err(&few, "dense", &[]);
    assert!(
        e.contains("expected correspondence, landmarks or reconstruction"),
        "{e}"
    );
    let e = err(&few, "landmarks", &["--split", "validation"]);
    assert!(e.contains("expected test, train or all"), "{e}");
}

#[test]
fn a_withheld_release_publishes_the_test_scans_and_seals_their_answers() {
    let dir = common::tempdir("release-withheld");
    let recipe = reduced_demo(&dir);
    let plan = build(&recipe);
    let corpus = dir.join("demo-corpus");
    let s = release::release_with(
        &plan,
        &release::ReleaseOptions {
            withhold_test: true,
            ..Default::default()
        },
    )
    .unwrap();
    let rel = corpus.join("releases/0.1.0");
    let sealed = corpus.join("releases/0.1.0.sealed");
    assert_eq!(
        s.sealed.as_ref().map(|x| x.0.clone()),
        Some(plan.releases.join("0.1.0.sealed"))
    );
    let test = test_faces(&corpus);
    assert!(!test.is_empty());

    // Public: the test scans byte for byte, none of the answers.
    for f in &test {
        let scan = std::fs::read(corpus.join(format!("synth/{f}.txt"))).unwrap();
        assert_eq!(
            std::fs::read(rel.join(format!("scans/{f}.txt"))).unwrap(),
            scan
        );
        assert!(!rel.join(format!("corpus/meshes/{f}.off")).exists(), "{f}");
        assert!(
            sealed.join(format!("corpus/meshes/{f}.off")).is_file(),
            "{f}"
        );
    }
    for f in [
        "corpus/shapes.parquet",
        "corpus/landmarks.parquet",
        "data/shapes/test.parquet",
        "data/landmarks/test.parquet",
    ] {
        assert!(!rel.join(f).exists(), "{f} is published");
        assert!(sealed.join(f).is_file(), "{f} is not sealed");
    }
    assert!(rel.join("data/shapes/train.parquet").is_file());
    let m = release::read_release_manifest(&rel).unwrap();
    assert_eq!(m.withheld.len(), 4 + test.len(), "{:?}", m.withheld);
    let sm = std::fs::read(sealed.join("manifest.json")).unwrap();
    assert_eq!(
        m.sealed_manifest_blake3.as_deref(),
        Some(blake3::hash(&sm).to_hex().as_str())
    );
    let card = std::fs::read_to_string(rel.join("README.md")).unwrap();
    assert!(card.contains("**The test split is withheld.**"), "{card}");
    assert!(card.contains(m.sealed_manifest_blake3.as_deref().unwrap()));
    assert!(
        !card.contains("data/shapes/test.parquet"),
        "the card points to a withheld file"
    );
    let r = release::verify(&rel).unwrap();
    assert!(r.ok(), "{r:?}");
    assert!(r.sealed.is_some(), "{r:?}");

    // Scoring reads the sealed part; without it only the train split.
    let sub = dir.join("sub");
    std::fs::create_dir_all(&sub).unwrap();
    for f in common::read_faces_str(&corpus, "split")
        .iter()
        .map(|x| &x.0)
    {
        std::fs::copy(
            corpus.join(format!("meshes/{f}.off")),
            sub.join(format!("{f}.off")),
        )
        .unwrap();
    }
    let s = score_json(&rel, &sub, "correspondence", &[]);
    assert_eq!(s["faces"].as_array().unwrap().len(), test.len());
    assert!(f(&s, &["overall", "max_mm"]) < 1e-3);
    let away = dir.join("kept-elsewhere");
    std::fs::rename(&sealed, &away).unwrap();
    let r = score_args(&rel, &sub, "correspondence", &[]);
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && e.contains("give --sealed DIR"),
        "{e}"
    );
    let with = score_json(
        &rel,
        &sub,
        "correspondence",
        &["--sealed", away.to_str().unwrap()],
    );
    assert_eq!(with["overall"], s["overall"]);
    let train = score_json(&rel, &sub, "correspondence", &["--split", "train"]);
    let train_corpus = score_json(&corpus, &sub, "correspondence", &["--split", "train"]);
    assert_eq!(train["overall"], train_corpus["overall"]);
    assert!(f(&train, &["overall", "n"]) > 0.0);

    // A changed sealed file is named, by score and by verify.
    let p = away.join("corpus/shapes.parquet");
    let mut bytes = std::fs::read(&p).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 1;
    std::fs::write(&p, bytes).unwrap();
    let r = score_args(
        &rel,
        &sub,
        "correspondence",
        &["--sealed", away.to_str().unwrap()],
    );
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && e.contains("changed since the release"),
        "{e}"
    );
    std::fs::rename(&away, &sealed).unwrap();
    let r = release::verify(&rel).unwrap();
    assert!(
        r.problems
            .iter()
            .any(|p| p.contains("changed since the release")),
        "{r:?}"
    );

    // A sealed folder without its release is refused, not overwritten.
    let e = release::release_with(
        &plan,
        &release::ReleaseOptions {
            version: Some("0.2.0".into()),
            withhold_test: true,
            ..Default::default()
        },
    )
    .map(|_| ())
    .and_then(|_| {
        std::fs::remove_dir_all(corpus.join("releases/0.2.0")).unwrap();
        release::release_with(
            &plan,
            &release::ReleaseOptions {
                version: Some("0.2.0".into()),
                ..Default::default()
            },
        )
        .map(|_| ())
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("a sealed folder of 0.2.0 exists without its release"),
        "{e}"
    );
    assert!(corpus.join("releases/0.2.0.sealed/manifest.json").is_file());
}

#[test]
fn the_baselines_reproduce_the_corpus_with_its_own_preset_and_fill_the_card() {
    let (dir, corpus, rel) = scored_demo();
    let card = std::fs::read_to_string(rel.join("README.md")).unwrap();
    let table = card
        .split("**Baselines**")
        .nth(1)
        .expect("no baselines in the card");
    for row in [
        "| mean face | correspondence |",
        "| mean face | reconstruction |",
        "| preset thesis | correspondence |",
        "| dense truth | correspondence |",
        "| detected landmarks | landmarks |",
        "| registered landmarks | landmarks |",
    ] {
        assert!(table.contains(row), "{row} missing:\n{table}");
    }
    let b: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rel.join("benchmark/baselines.json")).unwrap())
            .unwrap();
    let named = |n: &str, task: &str| {
        b["baselines"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["name"] == n && x["score"]["task"] == task)
            .unwrap_or_else(|| panic!("{n} {task}"))
            .clone()
    };
    // Registering does better than not registering.
    let mean = f(
        &named("mean face", "correspondence"),
        &["score", "overall", "mean_mm"],
    );
    let thesis = f(
        &named("preset thesis", "correspondence"),
        &["score", "overall", "mean_mm"],
    );
    assert!(thesis < mean, "thesis {thesis} mm, mean face {mean} mm");

    // The baseline path prepares and registers the scans as the build did:
    // under another name, the corpus's own preset gives the corpus back.
    let mut plan = Plan::load(&dir.join("recipes/demo.toml")).unwrap();
    plan.preset = "renamed".into();
    let work = dir.join("baseline-work");
    let own = release::baselines::run(&plan, corpus, &work).unwrap();
    let default = own
        .baselines
        .iter()
        .find(|x| x.name == "preset default")
        .unwrap_or_else(|| panic!("{:?}", own.notes));
    assert!(
        default.score.overall.max_mm < 1e-3,
        "{:?}",
        default.score.overall
    );
}

/// MeshMonk among the baselines: run by `.ci/run` with
/// `FACECORPUS_PEER_PYTHON` naming a Python that has `pip install meshmonk
/// numpy` (it is not a dependency of the plain test command).
#[test]
#[ignore = "needs MeshMonk: .ci/run installs it and runs this with --ignored"]
fn meshmonk_is_scored_as_a_baseline_when_its_python_is_given() {
    let py = std::env::var(release::baselines::PEER_PYTHON).unwrap_or_else(|_| {
        panic!(
            "set {} to a Python with `pip install meshmonk numpy` (.ci/run makes one)",
            release::baselines::PEER_PYTHON
        )
    });
    assert!(
        std::process::Command::new(&py)
            .args(["-c", "import meshmonk"])
            .status()
            .is_ok_and(|s| s.success()),
        "{py} cannot import meshmonk"
    );
    let dir = common::tempdir("release-meshmonk");
    let recipe = reduced_demo(&dir);
    let plan = build(&recipe);
    let corpus = dir.join("demo-corpus");
    let work = dir.join("work");
    let b = release::baselines::run(&plan, &corpus, &work).unwrap();
    let mm = b
        .baselines
        .iter()
        .find(|x| x.name == "MeshMonk")
        .unwrap_or_else(|| panic!("no MeshMonk baseline: {:?}", b.notes));
    assert!(mm.description.contains("MeshMonk 0."), "{}", mm.description);
    assert_eq!(mm.score.faces.len(), test_faces(&corpus).len());
    // A registration: closer to the truth than the unregistered mean face
    // is to the corpus, and not the corpus itself.
    let t = mm.truth_score.as_ref().expect("the reduced demo has truth");
    let mean = b.baselines.iter().find(|x| x.name == "mean face").unwrap();
    assert!(t.overall.mean_mm.is_finite() && mm.score.overall.mean_mm > 0.01);
    assert!(
        mm.score.overall.mean_mm < 2.0 * mean.score.overall.mean_mm,
        "MeshMonk {} mm, mean face {} mm",
        mm.score.overall.mean_mm,
        mean.score.overall.mean_mm
    );
    // The same score a second time: the card's bytes do not depend on the run.
    let again = release::baselines::run(&plan, &corpus, &dir.join("work2")).unwrap();
    let mm2 = again
        .baselines
        .iter()
        .find(|x| x.name == "MeshMonk")
        .unwrap();
    assert_eq!(mm2.score, mm.score);
}

#[test]
fn a_release_whose_test_scans_moved_leaves_their_baselines_out_with_the_reason() {
    let dir = common::tempdir("release-moved-scans");
    let recipe = reduced_demo(&dir);
    let plan = build(&recipe);
    let corpus = dir.join("demo-corpus");
    let gone = &test_faces(&corpus)[0];
    std::fs::rename(
        corpus.join(format!("synth/{gone}.txt")),
        dir.join(format!("{gone}.txt")),
    )
    .unwrap();
    let s = release::release(&plan, None).unwrap();
    let card = std::fs::read_to_string(s.dir.join("README.md")).unwrap();
    assert!(
        card.contains("Left out: presets, MeshMonk and dense truth: 1 of the"),
        "{card}"
    );
    // The baselines that need only the corpus are still there.
    assert!(card.contains("| mean face | correspondence |"), "{card}");
    assert!(
        card.contains("| registered landmarks | landmarks |"),
        "{card}"
    );
    assert!(release::verify(&s.dir).unwrap().ok());
}

#[test]
fn a_guided_corpus_s_card_names_its_model_fit_between_refit_and_icp() {
    let dir = common::tempdir("release-guided");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    let recipe = folder_recipe(&dir);
    let base = std::fs::read_to_string(&recipe).unwrap();
    let all_train = format!("{base}\n[split]\ntest_fraction = 0.0\n");
    std::fs::write(&recipe, &all_train).unwrap();
    build(&recipe);
    let models = dir.join("model-a");
    std::fs::create_dir_all(&models).unwrap();
    for f in ["shape-model.npz", "model.json"] {
        std::fs::copy(dir.join("out/model").join(f), models.join(f)).unwrap();
    }
    std::fs::write(
        &recipe,
        format!("{all_train}\n[register.prior]\nmodel = \"model-a\"\n"),
    )
    .unwrap();
    let plan = build(&recipe);
    let s = release::release(&plan, None).unwrap();
    let card = std::fs::read_to_string(s.dir.join("README.md")).unwrap();
    // The methods table comes first (the step and timing tables list the
    // stages too, with numbers).
    let rows: Vec<&str> = card
        .lines()
        .filter(|l| {
            ["| refit |", "| prior |", "| icp |"]
                .iter()
                .any(|p| l.starts_with(p))
        })
        .take(3)
        .collect();
    assert!(rows[0].starts_with("| refit |") && rows[2].starts_with("| icp |"));
    assert!(
        rows[1].contains("model-a/shape-model.npz") && rows[1].contains("noise_mm"),
        "{}",
        rows[1]
    );
    assert!(!rows[1].contains(dir.to_str().unwrap()), "{}", rows[1]);
}

/// A rejected scan keeps its row: the card's table of rejected scans gives
/// its stage code beside the reason, as `faces.parquet` does.
#[test]
fn the_card_lists_a_rejected_scan_with_its_stage_code() {
    let dir = common::tempdir("release-rejected");
    synth::write_dataset(&dir.join("scans"), &small()).unwrap();
    std::fs::write(dir.join("scans/face_bad.txt"), "Vertices 2\n0 0 0\n").unwrap();
    let plan = Plan::load(&folder_recipe(&dir)).unwrap();
    let s = pipeline::build(
        &plan,
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.rejected.len(), 1, "{:?}", s.rejected);
    let codes = common::read_faces_str(&dir.join("out"), "reason_code");
    for (id, code) in &codes {
        assert_eq!(
            code.as_deref(),
            (id == "face_bad").then_some("read"),
            "{id}"
        );
    }
    let r = release::release_with(
        &plan,
        &release::ReleaseOptions {
            no_baselines: true,
            ..Default::default()
        },
    )
    .unwrap();
    let card = std::fs::read_to_string(r.dir.join("README.md")).unwrap();
    assert!(
        card.contains("| face | source | stage | reason |"),
        "{card}"
    );
    let row = card
        .lines()
        .find(|l| l.starts_with("| `face_bad` |"))
        .unwrap_or_else(|| panic!("no row for face_bad in:\n{card}"));
    assert!(
        row.contains("| `read` |") && row.contains("face_bad.txt"),
        "{row}"
    );
}
