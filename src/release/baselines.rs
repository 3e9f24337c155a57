//! The baselines a release scores through `build-corpus score` and shows
//! in its data card: what simple or alternative methods score on the test
//! split, so that a submitted method's score has something to stand
//! beside.
//!
//! | baseline | task | what |
//! |---|---|---|
//! | `mean face` | correspondence, reconstruction | the corpus's average face, aligned to each face by a similarity on its landmarks: a method that registers nothing |
//! | `preset <name>` | correspondence | each test scan prepared as the build does and registered with the other presets (`register::RegisterParams::preset`, without the recipe's overrides), from the landmarks the build used |
//! | `MeshMonk` | correspondence | MeshMonk's pyramid registration (default parameters) of the reference, aligned on the landmarks, onto each prepared test scan, when the Python named by `FACECORPUS_PEER_PYTHON` (default `python3`) imports `meshmonk` (`scripts/meshmonk_baseline.py`) |
//! | `dense truth` | correspondence | the true positions of the reference's vertices on each scan (only when the recipe gives truth files): how far the corpus itself is from the truth, in the scorer's terms; with it, every other correspondence baseline is also scored against the truth ([`Baseline::truth_score`]) |
//! | `detected landmarks` | landmarks | the landmarks the build detected (only when it detects) |
//! | `registered landmarks` | landmarks | the reference's landmarks where the registration carried them |
//!
//! The corpus's own preset is not a baseline: it scores 0 against itself
//! by construction. A baseline that cannot be computed (no test face, a
//! registration that fails) is left out with the reason in
//! [`Baselines::notes`].

use crate::anatomy::Landmarks;
use crate::corpus::record::FaceInput;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::pipeline::PreparedScan;
use crate::recipe::Plan;
use crate::register::Reference;
use crate::score::{self, Alignment, Score, Split, SubmissionFrame, Task};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The presets tried as baselines (besides the corpus's own).
pub const PRESETS: [&str; 2] = ["default", "thesis"];

/// One baseline's score.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Baseline {
    /// Its name (`mean face`, `preset thesis`, ...).
    pub name: String,
    /// What it is, in one sentence.
    pub description: String,
    /// Its score against the corpus.
    pub score: Score,
    /// Correspondence baselines of a corpus with dense truth: the same
    /// submission scored against the truth (`score --truth`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth_score: Option<Score>,
    /// The work folder it was scored from (not kept after the release).
    #[serde(skip)]
    pub submission: String,
}

/// Every baseline of a release, and why any was left out.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Baselines {
    /// The scores, in the order of the module's table.
    pub baselines: Vec<Baseline>,
    /// Baselines left out, each with the reason.
    pub notes: Vec<String>,
}

/// Scores the baselines of the corpus frozen in `corpus_dir` (built from
/// `plan`), writing their submissions under `work` (a folder the caller
/// removes).
pub fn run(plan: &Plan, corpus_dir: &Path, work: &Path) -> Result<Baselines> {
    let corpus = super::read::Corpus::read(corpus_dir)?;
    let test: Vec<&super::read::FaceRow> = corpus
        .faces
        .iter()
        .filter(|f| f.ok() && f.split == "test")
        .collect();
    if test.is_empty() {
        let mut out = Baselines::default();
        out.notes
            .push("no registered test face: the baselines score the test split".into());
        return Ok(out);
    }
    let lm_of = |origin: &str| -> Result<BTreeMap<String, Landmarks>> {
        score::landmarks_table(&corpus_dir.join("landmarks.parquet"), origin)
    };
    let mut r = Run {
        plan,
        corpus_dir,
        work,
        ids: test.iter().map(|f| f.face.clone()).collect(),
        file_lm: lm_of("file")?,
        detected_lm: lm_of("detected")?,
        registered_lm: lm_of("registered")?,
        out: Baselines::default(),
    };
    // The reference and the scans are read again from where the recipe
    // names them: when they moved since the build, the baselines that need
    // them are left out (with the reason), not the release.
    let reference = match crate::pipeline::load_reference(&crate::pipeline::ReferenceParams::of(
        plan,
    )) {
        Ok((reference, _)) => reference,
        Err(e) => {
            r.out.notes.push(format!(
                "mean face, presets, MeshMonk and dense truth: the reference cannot be read again ({e})"
            ));
            return r.finish();
        }
    };
    let avg = corpus.mesh("average.off")?;
    let anchors = crate::landmarks::anchor(&reference.landmarks, &reference.mesh)?;
    r.mean_face(&avg, &anchors)?;

    // The other presets and the dense truth, from the scans prepared again.
    let inputs = match crate::pipeline::discover(plan) {
        Ok(i) => i,
        Err(e) => {
            r.out.notes.push(format!(
                "presets, MeshMonk and dense truth: the scans cannot be found again ({e})"
            ));
            return r.finish();
        }
    };
    let faces: Vec<&FaceInput> = inputs.iter().filter(|f| r.ids.contains(&f.id)).collect();
    if faces.len() != r.ids.len() {
        let note = format!(
            "presets, MeshMonk and dense truth: {} of the {} test scans are no longer in the input folder",
            r.ids.len() - faces.len(),
            r.ids.len()
        );
        r.out.notes.push(note);
        return r.finish();
    }
    let hashes: BTreeMap<&str, &str> = test
        .iter()
        .map(|f| (f.face.as_str(), f.source_blake3.as_str()))
        .collect();
    let prepared = match r.prepare_again(&faces, &hashes, &reference) {
        Ok(p) => p,
        Err(e) => {
            r.out.notes.push(format!(
                "presets and dense truth: a test scan could not be prepared again ({e})"
            ));
            return r.finish();
        }
    };
    r.presets(&faces, &prepared, &reference, &anchors)?;
    match meshmonk(&reference, &faces, &prepared, work) {
        Ok(Some(version)) => {
            let b = Baseline {
                name: "MeshMonk".into(),
                description: format!("MeshMonk {version}'s pyramid registration with its default parameters of the reference, aligned by a similarity on the landmarks, onto each test scan as the build prepared it"),
                score: r.score_dir("meshmonk", Task::Correspondence)?,
                truth_score: None,
                submission: "meshmonk".into(),
            };
            r.out.baselines.push(b);
        }
        Ok(None) => r.out.notes.push(format!(
            "MeshMonk: not installed for `{}` (pip install meshmonk numpy; {PEER_PYTHON} names another Python)",
            peer_python()
        )),
        Err(e) => r.out.notes.push(format!("MeshMonk: {e}")),
    }
    if prepared.iter().all(|p| p.truth.is_some()) {
        r.dense_truth(&faces, &prepared, &reference)?;
    }
    r.finish()
}

/// The baselines of one release being scored.
struct Run<'a> {
    plan: &'a Plan,
    corpus_dir: &'a Path,
    work: &'a Path,
    /// The registered test faces.
    ids: Vec<String>,
    /// The corpus's landmarks by origin.
    file_lm: BTreeMap<String, Landmarks>,
    detected_lm: BTreeMap<String, Landmarks>,
    registered_lm: BTreeMap<String, Landmarks>,
    out: Baselines,
}

impl Run<'_> {
    /// The landmarks face `id` was registered from.
    fn used(&self, id: &str) -> Option<Landmarks> {
        if self.plan.detects() {
            self.detected_lm.get(id).map(|l| {
                Landmarks(
                    l.0.iter()
                        .filter(|(n, _)| self.plan.registration_landmarks.contains(n))
                        .map(|(n, p)| (*n, *p))
                        .collect(),
                )
            })
        } else {
            self.file_lm.get(id).cloned()
        }
    }

    /// The score of the submission in the work folder `name` for `task`
    /// (the test split, in the corpus's frame, after a similarity).
    fn score_dir(&self, name: &str, task: Task) -> Result<Score> {
        score::score(&score::Request {
            target: self.corpus_dir.to_path_buf(),
            submission: self.work.join(name),
            task,
            split: Split::Test,
            frame: SubmissionFrame::Corpus,
            alignment: Alignment::Similarity,
            sealed: None,
            truth: None,
        })
    }

    /// The mean face baseline: the corpus's average face `avg`, aligned on
    /// each face's landmarks (the reference's `anchors` carried onto it).
    fn mean_face(&mut self, avg: &Mesh, anchors: &[crate::landmarks::Anchor]) -> Result<()> {
        let avg_lm = Landmarks(
            anchors
                .iter()
                .map(|a| (a.name, a.position(&avg.positions)))
                .collect(),
        );
        let dir = self.work.join("mean");
        let mut placed = true;
        for id in &self.ids {
            let Some(target) = self.file_lm.get(id).cloned().or_else(|| self.used(id)) else {
                placed = false;
                break;
            };
            let names = avg_lm.shared_names(&target);
            let src: Vec<[f64; 3]> = names.iter().filter_map(|n| avg_lm.get(*n)).collect();
            let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| target.get(*n)).collect();
            let Ok(t) = crate::geometry::tps::umeyama(&src, &dst, None) else {
                placed = false;
                break;
            };
            let moved = |p: [f64; 3]| crate::geometry::tps::apply_linear(&t, p);
            let m = Mesh::new(
                avg.positions.iter().map(|p| moved(*p)).collect(),
                avg.triangles.clone(),
            );
            write_submission(&dir, id, Some(&m), Some(&avg_lm.map(moved)))?;
        }
        if placed {
            let what = "the corpus's average face, aligned to each face by a similarity on its landmarks (no registration)";
            for task in [Task::Correspondence, Task::Reconstruction] {
                let b = Baseline {
                    name: "mean face".into(),
                    description: what.into(),
                    score: self.score_dir("mean", task)?,
                    truth_score: None,
                    submission: "mean".into(),
                };
                self.out.baselines.push(b);
            }
        } else {
            self.out.notes.push(
                "mean face: a test face has fewer than 3 landmarks in common with the reference"
                    .into(),
            );
        }
        Ok(())
    }

    /// The test scans `faces` prepared again as the build did (despiked,
    /// smoothed, with the landmarks it registered from), each checked
    /// against the hash the corpus recorded (`hashes`).
    fn prepare_again(
        &self,
        faces: &[&FaceInput],
        hashes: &BTreeMap<&str, &str>,
        reference: &Reference,
    ) -> Result<Vec<PreparedScan>> {
        let plan = self.plan;
        let ingest = crate::pipeline::IngestParams::of(plan);
        let prepared: Vec<Result<PreparedScan>> = faces
            .par_iter()
            .map(|f| {
                let bytes = std::fs::read(&f.path).map_err(|e| Error::io(&f.path, e))?;
                let h = blake3::hash(&bytes).to_hex().to_string();
                if hashes.get(f.id.as_str()) != Some(&h.as_str()) {
                    return Err(Error::input(
                        f.path.display().to_string(),
                        "changed since the corpus was built",
                    ));
                }
                let lm_ok = f.landmarks.is_file();
                let p = crate::pipeline::prepare(
                    &ingest,
                    f,
                    &bytes,
                    lm_ok,
                    reference.mesh.n_vertices(),
                )?;
                let p = crate::pipeline::despike_stage(p, &plan.despike);
                let mut p = crate::pipeline::smooth_stage(p, &plan.smooth);
                if let Some(l) = self.used(&f.id) {
                    p.landmarks = l;
                }
                Ok(p)
            })
            .collect();
        prepared.into_iter().collect()
    }

    /// The other presets' baselines: each prepared scan registered with
    /// the preset's parameters (gates off).
    fn presets(
        &mut self,
        faces: &[&FaceInput],
        prepared: &[PreparedScan],
        reference: &Reference,
        anchors: &[crate::landmarks::Anchor],
    ) -> Result<()> {
        let mut gates = self.plan.gates.clone();
        gates.enabled = false;
        for preset in PRESETS.iter().filter(|p| **p != self.plan.preset) {
            let Some(params) = crate::register::RegisterParams::preset(preset) else {
                continue;
            };
            let shapes: Vec<Result<Vec<[f64; 3]>>> = faces
                .par_iter()
                .zip(prepared)
                .map(|(f, p)| {
                    match crate::pipeline::register_and_measure(
                        &params, &gates, reference, anchors, p, None, None, &f.path,
                    )? {
                        crate::pipeline::Measured::Face(r) => Ok(r.shape.positions),
                        crate::pipeline::Measured::Refused(_, why) => {
                            Err(Error::input(f.path.display().to_string(), why.join("; ")))
                        }
                    }
                })
                .collect();
            let name = format!("preset-{preset}");
            let mut ok = true;
            for (f, s) in faces.iter().zip(shapes) {
                match s {
                    Ok(pos) => write_submission(
                        &self.work.join(&name),
                        &f.id,
                        Some(&Mesh::new(pos, reference.mesh.triangles.clone())),
                        None,
                    )?,
                    Err(e) => {
                        self.out
                            .notes
                            .push(format!("preset {preset}: {} did not register ({e})", f.id));
                        ok = false;
                        break;
                    }
                }
            }
            if ok {
                let b = Baseline {
                    name: format!("preset {preset}"),
                    description: format!("each test scan prepared as the build does and registered from the same landmarks with the `{preset}` preset (without the recipe's [register] overrides)"),
                    score: self.score_dir(&name, Task::Correspondence)?,
                    truth_score: None,
                    submission: name.clone(),
                };
                self.out.baselines.push(b);
            }
        }
        Ok(())
    }

    /// The dense truth baseline, and every correspondence baseline scored
    /// against the truth too.
    fn dense_truth(
        &mut self,
        faces: &[&FaceInput],
        prepared: &[PreparedScan],
        reference: &Reference,
    ) -> Result<()> {
        for (f, p) in faces.iter().zip(prepared) {
            let truth = p.truth.clone().unwrap_or_default();
            write_submission(
                &self.work.join("truth"),
                &f.id,
                Some(&Mesh::new(truth, reference.mesh.triangles.clone())),
                None,
            )?;
        }
        let b = Baseline {
            name: "dense truth".into(),
            description: "the true position of every reference vertex on each scan (the recipe's truth files): how far this corpus is from the truth".into(),
            score: self.score_dir("truth", Task::Correspondence)?,
            truth_score: None,
            submission: "truth".into(),
        };
        self.out.baselines.push(b);
        let (corpus_dir, work) = (self.corpus_dir, self.work);
        for b in self
            .out
            .baselines
            .iter_mut()
            .filter(|b| b.score.task == Task::Correspondence && b.submission != "truth")
        {
            b.truth_score = Some(score::score(&score::Request {
                target: corpus_dir.to_path_buf(),
                submission: work.join(&b.submission),
                task: Task::Correspondence,
                split: Split::Test,
                frame: SubmissionFrame::Corpus,
                alignment: Alignment::Similarity,
                sealed: None,
                truth: Some(work.join("truth")),
            })?);
        }
        Ok(())
    }

    /// The landmark baselines, after the others.
    fn finish(mut self) -> Result<Baselines> {
        let out = std::mem::take(&mut self.out);
        let score_dir = |name: &str, task: Task| self.score_dir(name, task);
        finish(
            out,
            &self.ids,
            &self.detected_lm,
            &self.registered_lm,
            self.work,
            score_dir,
        )
    }
}

/// The environment variable naming the Python that has MeshMonk (default
/// `python3`).
pub const PEER_PYTHON: &str = "FACECORPUS_PEER_PYTHON";

/// The MeshMonk baseline's script, written into the work folder to run.
const MESHMONK_SCRIPT: &str = include_str!("../../scripts/meshmonk_baseline.py");

fn peer_python() -> String {
    std::env::var(PEER_PYTHON).unwrap_or_else(|_| "python3".into())
}

/// Registers the reference onto each prepared test scan with MeshMonk
/// (`scripts/meshmonk_baseline.py`) into `work/meshmonk/`; the MeshMonk
/// version, or `None` when the peer Python cannot import it.
fn meshmonk(
    reference: &crate::register::Reference,
    faces: &[&crate::corpus::record::FaceInput],
    prepared: &[crate::pipeline::PreparedScan],
    work: &Path,
) -> Result<Option<String>> {
    let py = peer_python();
    let found = std::process::Command::new(&py)
        .args(["-c", "import meshmonk, numpy"])
        .output();
    if !found.is_ok_and(|o| o.status.success()) {
        return Ok(None);
    }
    let input = work.join("meshmonk-in");
    std::fs::create_dir_all(&input).map_err(|e| Error::io(&input, e))?;
    for (f, p) in faces.iter().zip(prepared) {
        let names = reference.landmarks.shared_names(&p.landmarks);
        let src: Vec<[f64; 3]> = names
            .iter()
            .filter_map(|n| reference.landmarks.get(*n))
            .collect();
        let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| p.landmarks.get(*n)).collect();
        let t = crate::geometry::tps::umeyama(&src, &dst, None).map_err(|e| {
            Error::input(
                f.path.display().to_string(),
                format!("cannot align the reference on its landmarks ({e})"),
            )
        })?;
        let floating = Mesh::new(
            reference
                .mesh
                .positions
                .iter()
                .map(|q| crate::geometry::tps::apply_linear(&t, *q))
                .collect(),
            reference.mesh.triangles.clone(),
        );
        crate::io::write_mesh(&input.join(format!("{}.floating.off", f.id)), &floating)?;
        let plain = Mesh::new(p.mesh.positions.clone(), p.mesh.triangles.clone());
        crate::io::write_mesh(&input.join(format!("{}.scan.off", f.id)), &plain)?;
    }
    let script = work.join("meshmonk_baseline.py");
    crate::io::write_atomic(&script, MESHMONK_SCRIPT.as_bytes())?;
    let out = std::process::Command::new(&py)
        .arg(&script)
        .arg(&input)
        .arg(work.join("meshmonk"))
        .output()
        .map_err(|e| Error::io(&script, e))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err.lines().rev().take(3).collect();
        return Err(Error::external(
            "MeshMonk baseline",
            format!(
                "{py} {} failed ({}): {}",
                script.display(),
                out.status,
                tail.into_iter().rev().collect::<Vec<_>>().join(" / ")
            ),
        ));
    }
    let version = String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("meshmonk "))
        .unwrap_or("(version unknown)")
        .trim()
        .to_string();
    Ok(Some(version))
}

/// The landmark baselines, which need nothing but the corpus's tables.
fn finish(
    mut out: Baselines,
    ids: &[String],
    detected: &BTreeMap<String, Landmarks>,
    registered: &BTreeMap<String, Landmarks>,
    work: &Path,
    score_dir: impl Fn(&str, Task) -> Result<Score>,
) -> Result<Baselines> {
    for (name, table, what) in [
        (
            "detected landmarks",
            detected,
            "the landmarks the build detected on each scan",
        ),
        (
            "registered landmarks",
            registered,
            "the reference's landmarks where the registration carried them on each face",
        ),
    ] {
        if !ids.iter().all(|id| table.contains_key(id)) {
            continue;
        }
        let dir = name.replace(' ', "-");
        for id in ids {
            write_submission(&work.join(&dir), id, None, table.get(id))?;
        }
        out.baselines.push(Baseline {
            name: name.into(),
            description: what.into(),
            score: score_dir(&dir, Task::Landmarks)?,
            truth_score: None,
            submission: dir.clone(),
        });
    }
    Ok(out)
}

fn write_submission(
    dir: &Path,
    id: &str,
    mesh: Option<&Mesh>,
    lm: Option<&Landmarks>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    if let Some(m) = mesh {
        crate::io::write_mesh(&dir.join(format!("{id}.off")), m)?;
    }
    if let Some(l) = lm {
        crate::io::landmarks::write(
            &dir.join(format!("{id}.landmarks.json")),
            crate::frame::Units::Mm,
            l,
        )?;
    }
    Ok(())
}
