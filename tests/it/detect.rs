//! Automatic landmarks in the build: training on first use, the landmark
//! stage's cache, the accuracy tables, the sanity check's rejection, and
//! the one-scan `detect` and `register` commands agreeing with the build.

use crate::common;

use facecorpus::landmarks::trained::{ControlSource, TrainedModel};
use facecorpus::pipeline::{self, BuildOptions, BuildSummary};
use facecorpus::recipe::Plan;
use facecorpus::synth::{self, SynthOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn opts() -> SynthOptions {
    SynthOptions {
        faces: 10,
        scan_vertices: 12_000,
        reference_vertices: 5_000,
        seed: 9,
        ..Default::default()
    }
}

/// A detecting recipe over `scans`: the landmark files are ground truth
/// only. Small meshes need a smaller cluster (the default 100 vertices
/// suits 65,000-vertex scans).
fn recipe(dir: &Path, extra: &str) -> PathBuf {
    let r = dir.join("recipe.toml");
    std::fs::write(
        &r,
        format!(
            "[corpus]\nname = \"d\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\ntruth = \"{{stem}}.truth.off\"\n\n[reference]\nmesh = \"scans/reference.off\"\n\n[train]\ncluster_size = 25\ncv_folds = 3\n{extra}"
        ),
    )
    .unwrap();
    r
}

fn build(r: &Path) -> BuildSummary {
    pipeline::build(
        &Plan::load(r).unwrap(),
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap()
}

fn bytes_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = walkdir::WalkDir::new(dir)
        .sort_by_file_name()
        .into_iter()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_file())
        .map(|e| e.path().to_path_buf())
        .filter(|p| {
            let s = p.to_string_lossy();
            !s.contains(".cache") && !s.contains("timings") && !s.ends_with("build.json")
        })
        .map(|p| {
            (
                p.strip_prefix(dir).unwrap().display().to_string(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn detection_trains_on_first_use_caches_and_reports_accuracy() {
    let dir = common::tempdir("detect-build");
    synth::write_dataset(&dir.join("scans"), &opts()).unwrap();
    let r = recipe(&dir, "");
    let s = build(&r);
    let out = dir.join("out");
    assert!(s.rejected.is_empty(), "{:?}", s.rejected);
    assert_eq!(s.faces_ok, 10);
    assert_eq!(s.stage_runs.get("landmarks"), Some(&10));
    // The model was trained, is listed among the inputs with its hash, and
    // its report sits beside it.
    let model = out.join("landmark-model.json");
    assert!(model.is_file());
    assert!(out.join("landmark-model.report.md").is_file());
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let model_hash = blake3::hash(&std::fs::read(&model).unwrap())
        .to_hex()
        .to_string();
    assert!(manifest["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .any(|i| i["path"] == "model:landmark-model.json" && i["blake3"] == model_hash.as_str()));
    // Accuracy tables: every landmark, train and test rows, finite errors.
    let md = std::fs::read_to_string(out.join("landmark_accuracy.md")).unwrap();
    for name in facecorpus::LandmarkName::ALL {
        assert!(
            md.contains(&format!("| {} | all | 10 |", name.as_str())),
            "{name} missing:\n{md}"
        );
    }
    assert!(md.contains("| test |") && md.contains("| train |"));
    // Rebuild: nothing computed, same bytes.
    let before = bytes_of(&out);
    let s = build(&r);
    assert!(s.stage_runs.is_empty(), "{:?}", s.stage_runs);
    assert_eq!(before, bytes_of(&out));
    // An expert threshold change reruns landmarks and registration only.
    let r = recipe(&dir, "\n[landmarks.expert]\ntip_vertices = 15\n");
    let s = build(&r);
    let ran: Vec<&str> = s.stage_runs.keys().map(|k| k.as_str()).collect();
    assert_eq!(ran, vec!["icp", "landmarks", "measure", "refit", "tps"]);
    // Training again from the same data and seed gives the same model bytes.
    let plan = Plan::load(&r).unwrap();
    std::fs::remove_file(&model).unwrap();
    let t = pipeline::train(
        &plan,
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(t.model_blake3, model_hash);
    assert!(t.markdown.contains("| exocanthion_right |"));
    // With the seeds' spline on the expert rules' landmarks, the pipeline
    // runs the rules on the training faces: the seeds move (the rules are
    // not the ground truth) but stay near, and the offsets are learnt.
    let truth_model = TrainedModel::load(&model).unwrap();
    let r = recipe(
        &dir,
        "control_source = \"detected\"\nexpert_offsets = true\nrelief = [3.0, 6.0]\nrecentre = 1\nrefine = [\"subnasal\", \"pogonion\"]\n\
         mlp = { ensemble = 2 }\nrefined_seeds = true\nhole_distance = true\nmirror = [\"alare_right\", \"alare_left\"]\n\
         shape = { landmarks = [\"nasion\", \"pronasal\", \"subnasal\", \"cheilion_right\", \"cheilion_left\", \"endocanthion_right\", \"endocanthion_left\", \"alare_right\", \"alare_left\"], modes = 3 }\n",
    );
    std::fs::remove_file(&model).unwrap();
    let t = pipeline::train(
        &Plan::load(&r).unwrap(),
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    let detected_model = TrainedModel::load(&model).unwrap();
    assert_eq!(
        detected_model.params.control_source,
        ControlSource::Detected
    );
    // The rules shaped this model, so it carries their thresholds; the
    // model trained on true landmarks carries none.
    assert_eq!(detected_model.expert, Some(Plan::load(&r).unwrap().expert));
    assert_eq!(truth_model.expert, None);
    // Every expert landmark gets an offset, listed in the report: the rules
    // run on the training faces with the HKS steps they read, as online
    // (without them the neck sides went missing).
    let names: Vec<facecorpus::LandmarkName> = detected_model
        .expert_offsets
        .iter()
        .map(|o| o.name)
        .collect();
    assert_eq!(names, facecorpus::landmarks::trained::EXPERT.to_vec());
    assert!(
        t.markdown.contains("Learnt offsets") && t.markdown.contains("| subnasal | "),
        "{}",
        t.markdown
    );
    // The refined expert landmarks have classifiers of their own, listed
    // after the six in the report.
    let refined: Vec<facecorpus::LandmarkName> =
        detected_model.refined.iter().map(|l| l.name).collect();
    assert_eq!(
        refined,
        vec![
            facecorpus::LandmarkName::Subnasal,
            facecorpus::LandmarkName::Pogonion
        ]
    );
    assert!(
        t.markdown.contains("refined by classifiers")
            && t.markdown.matches("\n| pogonion | ").count() == 2,
        "{}",
        t.markdown
    );
    // The MLPs are ensembles of two, and the shape model is fitted on the
    // training faces' ground truth (the file round trip checked it).
    assert!(
        t.markdown
            .contains("Shape model (`[train.shape]`): 9 landmarks, 3 modes"),
        "{}",
        t.markdown
    );
    assert!(detected_model.landmarks.iter().all(|l| matches!(
        &l.mlp,
        Some(facecorpus::learn::Classifier::MlpEnsemble(m)) if m.len() == 2
    )));
    // The nostrils alone train on their mirror partner's samples too:
    // twice the positives of the eye corners (every face has all six).
    let positives = |n: facecorpus::LandmarkName| {
        t.report
            .landmarks
            .iter()
            .find(|l| l.name == n)
            .map(|l| l.positives)
            .unwrap()
    };
    let eye = positives(facecorpus::LandmarkName::ExocanthionRight);
    assert!(eye > 0);
    assert_eq!(positives(facecorpus::LandmarkName::AlareRight), 2 * eye);
    assert_eq!(positives(facecorpus::LandmarkName::AlareLeft), 2 * eye);
    assert_eq!(positives(facecorpus::LandmarkName::EndocanthionLeft), eye);
    // The six are seeded from the refined expert landmarks, and the
    // descriptor ends with the hole distance.
    assert!(detected_model.params.refined_seeds);
    assert_eq!(
        detected_model.layout.last(),
        Some(&facecorpus::landmarks::trained::Feature::HoleDistance)
    );
    let shape = detected_model.shape.as_ref().expect("a shape model");
    assert_eq!(shape.modes.len(), 3);
    assert_eq!(shape.mean.len(), 9);
    assert_eq!(shape.faces, t.report.faces);
    assert!(detected_model
        .expert_offsets
        .iter()
        .all(|o| o.faces >= 1 && o.faces <= 10 && o.offset_mm.iter().all(|v| v.is_finite())));
    let moved: Vec<f64> = truth_model
        .landmarks
        .iter()
        .zip(&detected_model.landmarks)
        .map(|(a, b)| facecorpus::mesh::dist(a.seed, b.seed))
        .collect();
    assert!(
        moved.iter().any(|&d| d > 0.01) && moved.iter().all(|&d| d < 10.0),
        "seeds moved by {moved:?} mm"
    );
    let s = build(&r);
    assert_eq!(s.faces_ok, 10, "{:?}", s.rejected);
    // A recipe whose expert thresholds contradict the model's is refused,
    // naming what differs; the frame-check and pose keys may differ.
    let text = std::fs::read_to_string(&r).unwrap();
    std::fs::write(
        &r,
        format!("{text}\n[landmarks.expert]\ntip_vertices = 15\npose = false\n"),
    )
    .unwrap();
    let e = pipeline::build(
        &Plan::load(&r).unwrap(),
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("other [landmarks.expert] thresholds")
            && e.contains("tip_vertices: recipe 15, model 20")
            && !e.contains("pose"),
        "{e}"
    );
    std::fs::write(&r, format!("{text}\n[landmarks.expert]\npose = false\n")).unwrap();
    let s = build(&r);
    assert_eq!(s.faces_ok, 10, "{:?}", s.rejected);
    // Retrained with those thresholds, the model carries them, and the
    // one-scan detection takes them from it, not from its own defaults.
    std::fs::write(
        &r,
        format!("{text}\n[landmarks.expert]\ntip_vertices = 15\n"),
    )
    .unwrap();
    std::fs::remove_file(&model).unwrap();
    pipeline::train(
        &Plan::load(&r).unwrap(),
        &BuildOptions {
            quiet: true,
            ..Default::default()
        },
    )
    .unwrap();
    let m = TrainedModel::load(&model).unwrap();
    assert_eq!(m.expert.map(|e| e.tip_vertices), Some(15));
    let used = facecorpus::single::model_expert(&Default::default(), Some(&m));
    assert_eq!(used.tip_vertices, 15);
    assert_eq!(
        facecorpus::single::model_expert(&Default::default(), Some(&truth_model)).tip_vertices,
        20
    );
}

#[test]
fn faces_whose_landmarks_fail_the_checks_are_reported_not_registered() {
    let dir = common::tempdir("detect-sanity");
    let scans = dir.join("scans");
    synth::write_dataset(&scans, &opts()).unwrap();
    // A shape check no face can pass: every face is rejected with its
    // path and the reason, and a build without a face publishes nothing.
    let r = recipe(&dir, "\n[landmarks]\nmax_residual_mm = 0.5\n");
    let opts = BuildOptions {
        quiet: true,
        ..Default::default()
    };
    let e = pipeline::build(&Plan::load(&r).unwrap(), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no face was accepted: all 10 scans"), "{e}");
    for k in 0..10 {
        let id = format!("face_{k:03}");
        let line = e
            .lines()
            .find(|l| l.contains(&format!("rejected {id}: [landmark_sanity] ")))
            .unwrap_or_else(|| panic!("{id} is not in: {e}"));
        assert!(
            line.contains(&format!("{id}.txt"))
                && line.contains("sanity check")
                && line.contains("mm from a similarity transform"),
            "{line}"
        );
    }
    assert!(!dir.join("out/manifest.json").exists());
    // With the default the same faces pass, and their detections enter
    // the accuracy table.
    let s = build(&recipe(&dir, ""));
    assert_eq!((s.faces_ok, s.rejected.len()), (10, 0), "{:?}", s.rejected);
    let md = std::fs::read_to_string(dir.join("out/landmark_accuracy.md")).unwrap();
    assert!(md.contains("| pronasal | all | 10 |"), "{md}");
}

#[test]
fn detect_and_register_commands_agree_with_the_build() {
    let dir = common::tempdir("detect-cli");
    let scans = dir.join("scans");
    synth::write_dataset(&scans, &opts()).unwrap();
    build(&recipe(&dir, ""));
    let out = dir.join("out");
    let exe = env!("CARGO_BIN_EXE_build-corpus");
    let model = out.join("landmark-model.json");
    let lm = dir.join("face_002.detected.json");
    let o = Command::new(exe)
        .args(["detect", scans.join("face_002.txt").to_str().unwrap()])
        .args(["--model", model.to_str().unwrap()])
        .args(["--out", lm.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let found = facecorpus::io::landmarks::read(&lm).unwrap().landmarks;
    assert_eq!(found.len(), 16);
    // The same points as the build's detected landmarks of that face.
    let file = std::fs::File::open(out.join("landmarks.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut matched = 0;
    for b in reader {
        let b = b.unwrap();
        let col = |n: &str| b.column_by_name(n).unwrap().clone();
        let face = col("face");
        let face = face
            .as_any()
            .downcast_ref::<arrow::array::StringArray>()
            .unwrap();
        let name = col("landmark");
        let name = name
            .as_any()
            .downcast_ref::<arrow::array::StringArray>()
            .unwrap();
        let origin = col("origin");
        let origin = origin
            .as_any()
            .downcast_ref::<arrow::array::StringArray>()
            .unwrap();
        let xyz: Vec<_> = ["x", "y", "z"]
            .iter()
            .map(|c| {
                col(c)
                    .as_any()
                    .downcast_ref::<arrow::array::Float64Array>()
                    .unwrap()
                    .clone()
            })
            .collect();
        for i in 0..b.num_rows() {
            if face.value(i) == "face_002" && origin.value(i) == "detected" {
                let n: facecorpus::LandmarkName = name.value(i).parse().unwrap();
                let p = found.get(n).unwrap();
                for k in 0..3 {
                    assert!((p[k] - xyz[k].value(i)).abs() < 1e-9, "{n}");
                }
                matched += 1;
            }
        }
    }
    assert_eq!(matched, 16);
    // register without --landmarks detects them and writes the build's mesh.
    let reg = dir.join("face_002.registered.off");
    let o = Command::new(exe)
        .args(["register", scans.join("face_002.txt").to_str().unwrap()])
        .args(["--reference", scans.join("reference.off").to_str().unwrap()])
        .args(["--model", model.to_str().unwrap()])
        .args(["--out", reg.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&reg).unwrap(),
        std::fs::read(out.join("meshes/face_002.off")).unwrap()
    );
}
