//! Training the landmark detector on the train split, once per recipe, and
//! its report.

use super::face::{front, Ctx, TrainInput};
use super::inputs::{discover, ensure_input, hash_inputs, split_of, ModelInfo};
use super::options::{thread_pool, BuildOptions};
use super::progress::Progress;
use super::stages::{hash_file, load_reference, ReferenceParams};
use crate::anatomy::Landmarks;
use crate::corpus::cache::{Cache, StageKey};
use crate::corpus::record::FaceInput;
use crate::error::{Error, Result};
use crate::io;
use crate::landmarks::trained::{
    ControlSource, TrainParams, TrainReport, TrainedModel, TrainingFace,
};
use crate::recipe::{InputMode, Plan};
use crate::register::Reference;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What training did.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Where the model was written.
    pub model_path: PathBuf,
    /// blake3 of the model file.
    pub model_blake3: String,
    /// The training report.
    pub report: TrainReport,
    /// The report as Markdown (written beside the model).
    pub markdown: String,
    /// Training faces skipped (no landmark file, or a failed stage), with the reason.
    pub skipped: Vec<(String, String)>,
    /// Seconds spent in training proper (features excluded).
    pub seconds: f64,
}

impl TrainOutcome {
    /// One line for the log.
    pub fn summary(&self) -> String {
        format!(
            "trained the landmark model on {} faces in {:.1} s ({} skipped): {} (blake3 {})",
            self.report.faces,
            self.seconds,
            self.skipped.len(),
            self.model_path.display(),
            &self.model_blake3[..16.min(self.model_blake3.len())]
        )
    }
}

/// A model trained on the expert rules' landmarks must be used with the
/// thresholds it was trained with.
pub(super) fn check_model_expert(
    model: Option<&TrainedModel>,
    expert: &crate::landmarks::expert::ExpertParams,
    path: &Path,
) -> Result<()> {
    let Some(trained) = model.and_then(|m| m.expert.as_ref()) else {
        return Ok(());
    };
    let diff = expert.differences(trained);
    if diff.is_empty() {
        return Ok(());
    }
    Err(Error::setting(
        path.display().to_string(),
        format!(
            "the landmark model was trained on the expert rules' landmarks with other [landmarks.expert] thresholds than the recipe's ({}): set the recipe's to the model's, or retrain it with `build-corpus train` (or delete it)",
            diff.iter()
                .map(|(k, ours, theirs)| format!("{k}: recipe {ours}, model {theirs}"))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    ))
}

/// The model must be relative to this reference's landmarks.
pub(super) fn check_model_reference(
    model: Option<&TrainedModel>,
    reference: &Landmarks,
    path: &Path,
) -> Result<()> {
    let Some(m) = model else { return Ok(()) };
    for (n, p) in &m.reference_landmarks.0 {
        let same = reference
            .get(*n)
            .is_some_and(|q| crate::mesh::dist(*p, q) < 1e-6);
        if !same {
            return Err(Error::input(
                path.display().to_string(),
                format!(
                    "the landmark model was trained against another reference (its {} differs); \
                     retrain it with `build-corpus train` or set landmarks.model",
                    n.as_str()
                ),
            ));
        }
    }
    Ok(())
}

/// The training report as Markdown: cross-validated true-positive rates
/// per landmark and classifier, as in the thesis's table 4.1.
pub fn train_markdown(report: &TrainReport, blake3: &str) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "# Landmark model\n\nblake3 `{blake3}`; {} training faces; colour {}.\n\n",
        report.faces,
        if report.colour {
            "used".to_string()
        } else {
            format!(
                "not used ({})",
                report.colour_note.clone().unwrap_or_default()
            )
        }
    );
    s.push_str("Cross-validated true-positive rates (%, folds grouped by face; class 0: not the landmark, class 1: the landmark), as in thesis table 4.1");
    if report.landmarks.len() > crate::landmarks::trained::TRAINED.len() {
        s.push_str(
            "; the rows after the six eye corners and nostrils are expert landmarks refined by classifiers of their own (`[train] refine`; their clusters surround the expert point, so the seed spread does not apply to them)",
        );
    }
    s.push_str(":\n\n");
    s.push_str("| landmark | faces | positives | negatives | seed spread (mm) | MLP class 0 | MLP class 1 | MLP average | AdaBoost class 0 | AdaBoost class 1 | AdaBoost average |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    let cv = |c: &Option<crate::learn::CvReport>| match c {
        Some(c) => format!(
            "{:.1} | {:.1} | {:.1}",
            100.0 * c.tpr[0],
            100.0 * c.tpr[1],
            100.0 * c.average
        ),
        None => "- | - | -".into(),
    };
    for l in &report.landmarks {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {} | {} |",
            l.name.as_str(),
            l.faces,
            l.positives,
            l.negatives,
            l.seed_spread_mm,
            cv(&l.cv_mlp),
            cv(&l.cv_adaboost)
        );
    }
    if let Some(sh) = &report.shape {
        let _ = writeln!(
            s,
            "\nShape model (`[train.shape]`): {} landmarks, {} modes from the ground truth of {} training faces; mode standard deviations {} mm. Online, a landmark more than {} mm from the fit is detected again around the fit's prediction (at most {} per face).",
            sh.params.landmarks.len(),
            sh.modes.len(),
            sh.faces,
            sh.variances
                .iter()
                .map(|v| format!("{:.2}", v.sqrt()))
                .collect::<Vec<_>>()
                .join(", "),
            sh.params.threshold_mm,
            sh.params.max_flagged
        );
    }
    if !report.expert_offsets.is_empty() {
        s.push_str("\nLearnt offsets added to the expert landmarks online (`[train] expert_offsets`; per axis, the median of ground truth minus expert point over the training faces; mm, canonical frame: x the subject's right, y toward the viewer, z up):\n\n| landmark | faces | x | y | z |\n|---|---:|---:|---:|---:|\n");
        for o in &report.expert_offsets {
            let [x, y, z] = o.offset_mm;
            let _ = writeln!(
                s,
                "| {} | {} | {x:+.2} | {y:+.2} | {z:+.2} |",
                o.name.as_str(),
                o.faces
            );
        }
    }
    s
}

/// Trains the landmark model of `plan` from the faces of its train split
/// that have landmark files, and writes it to `plan.model` with its
/// report (`<model>.report.md`, `.report.json`).
pub fn train(plan: &Plan, opts: &BuildOptions) -> Result<TrainOutcome> {
    if plan.mode == InputMode::Stress {
        return Err(Error::setting(
            plan.recipe_path.display().to_string(),
            "a stress benchmark's faces are test faces and are never trained on: train the model \
             with its own recipe (e.g. recipes/sfm.toml) and name it in [landmarks] model",
        ));
    }
    let pool = thread_pool(opts.threads)?;
    let (_lock, notes) = crate::corpus::own::hold(&plan.output, &plan.cache, "train")?;
    for n in notes.iter().filter(|_| !opts.quiet) {
        eprintln!("note: {n}");
    }
    pool.install(|| {
        if let Some(m) = ensure_input(plan)? {
            if !opts.quiet {
                eprintln!("{m}");
            }
        }
        let faces = discover(plan)?;
        let (reference, reference_key) = load_reference(&ReferenceParams::of(plan))?;
        let cache = Cache::at(&plan.cache);
        train_in_pool(plan, opts, &faces, &reference, &reference_key, &cache)
    })
}

/// What `build-corpus train --if-missing` did: the input generated when the
/// recipe generates it (and it was not there), then the landmark model
/// trained when the recipe detects with one and it is not there; `None`
/// for the model when none was needed or it was there. The first job of a
/// sharded build (`docs/scaling.md`), since a shard does neither.
pub fn train_if_missing(
    plan: &Plan,
    opts: &BuildOptions,
) -> Result<(Option<String>, Option<TrainOutcome>)> {
    if plan.detects() && plan.trained && !plan.model.is_file() {
        // Training generates the input first (and says so); a stress
        // benchmark's is refused there, with what to do instead.
        return Ok((None, Some(train(plan, opts)?)));
    }
    let pool = thread_pool(opts.threads)?;
    let (_lock, _) = crate::corpus::own::hold(&plan.output, &plan.cache, "train")?;
    let generated = pool.install(|| ensure_input(plan))?;
    Ok((generated, None))
}

pub(super) fn train_in_pool(
    plan: &Plan,
    opts: &BuildOptions,
    faces: &[FaceInput],
    reference: &Reference,
    reference_key: &StageKey,
    cache: &Cache,
) -> Result<TrainOutcome> {
    let model = ModelInfo::none(plan);
    let chosen: Vec<&FaceInput> = faces
        .iter()
        .filter(|f| split_of(&f.id, plan.split.seed, plan.split.test_fraction) == "train")
        .collect();
    let pb = Progress::new(chosen.len(), opts, "train");
    let ctx = Ctx {
        plan,
        cache,
        reference,
        reference_key,
        anchors: &[],
        model: &model,
        progress: &pb,
    };
    let need_hks = !plan.train.hks_steps.is_empty();
    let prepared: Vec<(String, TrainInput)> = chosen
        .par_iter()
        .map(|f| {
            let r = training_input(&ctx, f, need_hks);
            pb.face_done();
            pb.stage("", "idle");
            (f.id.clone(), r)
        })
        .collect();
    pb.finish();
    let mut skipped = Vec::new();
    let mut ok = Vec::new();
    for (id, r) in &prepared {
        match r {
            Ok(x) => ok.push((id, x)),
            Err(e) => skipped.push((id.clone(), e.clone())),
        }
    }
    let training: Vec<TrainingFace> = ok
        .iter()
        .map(|(id, (scan, feats, control))| TrainingFace {
            id,
            mesh: &scan.mesh,
            features: feats,
            landmarks: &scan.landmarks,
            control: control.as_ref(),
        })
        .collect();
    if training.is_empty() {
        return Err(Error::input(
            plan.model.display().to_string(),
            "no training face: the train split has no scan with a landmark file; add landmark files, \
             point landmarks.model to a trained model, or set landmarks.trained = false",
        ));
    }
    if !opts.quiet {
        eprintln!("training on {} faces", training.len());
    }
    let t = Instant::now();
    let params = train_params(plan, training.len(), opts.quiet);
    let (mut m, report) = crate::landmarks::trained::train(
        &reference.mesh,
        &reference.landmarks,
        &training,
        &params,
    )?;
    // A model whose control came from the rules carries their thresholds.
    if params.control_source == ControlSource::Detected {
        m.expert = Some(plan.expert);
    }
    let seconds = t.elapsed().as_secs_f64();
    if let Some(dir) = plan.model.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    m.save(&plan.model)?;
    let (hash, _) = hash_file(&plan.model)?;
    let markdown = train_markdown(&report, &hash);
    let base = plan.model.with_extension("");
    io::write_atomic(&base.with_extension("report.md"), markdown.as_bytes())?;
    let json = serde_json::to_vec_pretty(&report)
        .map_err(|e| Error::output("train report", e.to_string()))?;
    io::write_atomic(&base.with_extension("report.json"), &json)?;
    Ok(TrainOutcome {
        model_path: plan.model.clone(),
        model_blake3: hash,
        report,
        markdown,
        skipped,
        seconds,
    })
}

/// What training needs of one train-split face `f`: the prepared scan,
/// its features (without the principal directions; with the HKS steps
/// when `need_hks`) and, with detected control landmarks, the expert
/// rules' landmarks; or why the face is skipped.
fn training_input(ctx: &Ctx, f: &FaceInput, need_hks: bool) -> TrainInput {
    let (src, bytes, lm, lm_ok, truth) = hash_inputs(f).map_err(|e| e.to_string())?;
    if !lm_ok {
        return Err("no landmark file (training needs ground truth)".to_string());
    }
    let mut computed = Vec::new();
    let fr = front(ctx, f, (&src, &lm, &truth), &bytes, lm_ok, &mut computed)
        .map_err(|e| e.to_string())?;
    let a = fr.features.ok_or("the features stage did not run")?;
    let mut feats = if need_hks {
        a.features.expand()
    } else {
        a.features.expand_local()
    };
    // The expert rules see the features as online (with the
    // HKS steps they read), whatever the descriptor needs.
    let control = match ctx.plan.train.control_source {
        ControlSource::Truth => None,
        ControlSource::Detected => {
            let full;
            let seen = if need_hks {
                &feats
            } else {
                full = a.features.expand();
                &full
            };
            Some(
                crate::landmarks::expert::expert_landmarks(
                    &fr.scan.mesh,
                    seen,
                    fr.scan.mm_per_unit,
                    &ctx.plan.expert,
                )
                .map_err(|e| e.to_string())?
                .landmarks,
            )
        }
    };
    feats.dir1 = Vec::new();
    feats.dir2 = Vec::new();
    Ok((fr.scan, feats, control))
}

/// The recipe's training settings for `n` training faces: cross-validation
/// folds are grouped by face, so never more than faces (said unless
/// `quiet`).
fn train_params(plan: &Plan, n: usize, quiet: bool) -> TrainParams {
    // Cross-validation folds are grouped by face: never more than faces.
    let mut params = plan.train.clone();
    if params.cv_folds > n {
        params.cv_folds = if n >= 2 { n } else { 0 };
        if !quiet {
            eprintln!(
                "only {} training faces: {} cross-validation folds instead of {}",
                n, params.cv_folds, plan.train.cv_folds
            );
        }
    }
    params
}
