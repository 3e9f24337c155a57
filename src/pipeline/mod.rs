//! The stage graph: runs every face through its stages and reduces the corpus.
//!
//! Per face, in parallel (rayon), each stage keyed by content
//! ([`crate::corpus::cache`]):
//!
//! ```text
//! ingest -> clean -> normalise -> despike -> smooth -> [features] -> register (+ measure)
//! ```
//!
//! `ingest` reads the scan, its landmark file and its optional dense ground
//! truth and converts them to the canonical frame in mm; `clean` repairs the
//! mesh ([`crate::mesh::clean`]); `normalise` finds the unit-height scale
//! (thesis 3.2.2); `smooth` is Taubin smoothing; `despike` is the thesis's
//! spike removal (5.2.1, [`crate::geometry::spikes`]); `features` computes
//! the per-vertex features ([`crate::geometry::features`]) when something
//! uses them (the recipe's `features.export`); `register` is the TPS,
//! refit and normal-ray ICP ([`crate::register`]); `measure` computes the
//! distances of every step.
//!
//! Order: the thesis smooths first (3.2.2) and removes spikes "before
//! establishing the correspondence" (5.2.1), because the eye spikes trap
//! the landmark rules. Here `despike` runs *before* `smooth`: Taubin
//! smoothing spreads a one-vertex spike over its rings into a low bump
//! that no spike test can tell from the face (on tuning scans, 1,413
//! vertices stayed more than 1 mm off the true surface with the thesis's
//! order and rule, 755 with this order and the local rule, against 690
//! on the same scans without spikes; `docs/spikes.md`). The features,
//! the landmarks and the registration all see the despiked, smoothed
//! mesh.
//!
//! The artefacts of `despike` and `smooth` (the prepared scan), of
//! `features` (compact, [`CompactFeatures`](crate::geometry::features::CompactFeatures)) and of `register`+`measure`
//! (the face result) are kept in the cache, each with the wall time of
//! the stages that made it; `measure` shares the register entry because
//! it needs every intermediate step, which is too large to keep. A face
//! that fails any stage is reported with the reason and the build carries
//! on. Then, in id order and one face at a time, the corpus is written
//! ([`crate::corpus`]).

mod face;
mod inputs;
mod options;
mod progress;
mod stages;
mod train;

pub use inputs::*;
pub use options::*;
pub use stages::*;
pub use train::*;

use crate::corpus::cache::{Cache, StageKey};
use crate::corpus::record::{FaceInput, FaceRecord, Rejection};
use crate::error::{Error, Result};
use crate::landmarks::Anchor;
use crate::recipe::{InputMode, Plan};
use crate::register::Reference;
use face::{run_face, Ctx};
use progress::Progress;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::io::IsTerminal;
use std::time::Instant;

/// What a build did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BuildSummary {
    /// Faces with at least one stage computed.
    pub computed: usize,
    /// Faces entirely reused from the cache.
    pub reused: usize,
    /// Rejected faces: id, and the stage's code with the reason.
    pub rejected: Vec<(String, Rejection)>,
    /// Faces whose scan was read with warnings (data dropped): id and warnings.
    pub read_warnings: Vec<(String, Vec<String>)>,
    /// With `input.up = "auto"`: the ids of the scans the frame search
    /// found in each frame (`up/front`, e.g. `+y/+z`), in face order.
    pub frames: BTreeMap<String, Vec<String>>,
    /// Registered faces in the corpus.
    pub faces_ok: usize,
    /// Total ms computed per stage in this build.
    pub stage_ms: BTreeMap<String, f64>,
    /// Stage executions in this build.
    pub stage_runs: BTreeMap<String, usize>,
    /// Wall time of the whole build (s).
    pub seconds: f64,
    /// Things the user should know that did not stop the build (damaged
    /// cache entries that were recomputed, ...).
    pub warnings: Vec<String>,
    /// One line on the shape model (built, or why not); none when the
    /// recipe turns it off.
    pub model: Option<String>,
    /// The shard this build computed (no corpus written), if it was one.
    pub shard: Option<Shard>,
    /// Bytes of the cache entries of the build's faces.
    pub cache_bytes: u64,
    /// With [`BuildOptions::merge`]: the faces the merge had to compute
    /// (not in the cache), by the shard that should have computed them.
    pub missing: Vec<(u32, Vec<String>)>,
}

/// Builds (or updates) the corpus that `plan` describes; with
/// `opts.shard`, computes one shard's faces into the cache instead
/// ([`build_shard`]).
///
/// The build holds the output folder's lock throughout, writes only into a
/// folder it made, and publishes all or nothing; when no face is accepted
/// (or, with `strict`, any face is rejected) it fails and keeps the
/// previous corpus.
pub fn build(plan: &Plan, opts: &BuildOptions) -> Result<BuildSummary> {
    if let Some(shard) = opts.shard {
        return build_shard(plan, opts, shard);
    }
    let start = Instant::now();
    let pool = thread_pool(opts.threads)?;
    let (_lock, notes) = crate::corpus::own::hold(&plan.output, &plan.cache, "build")?;
    let mut s = pool.install(|| build_in_pool(plan, opts, start))?;
    s.warnings.splice(0..0, notes);
    Ok(s)
}

/// Computes the faces of one shard into the stage cache and writes no
/// corpus (the plain build after every shard, the merge, publishes it).
///
/// Shards run at once on many machines: a shard takes no lock (its cache
/// writes are content-addressed and atomic), never generates input and
/// never trains (its siblings would each do it): a generated input or a
/// landmark model that is not there yet is an error that says to run
/// `build-corpus train RECIPE --if-missing` first.
pub fn build_shard(plan: &Plan, opts: &BuildOptions, shard: Shard) -> Result<BuildSummary> {
    let start = Instant::now();
    let pool = thread_pool(opts.threads)?;
    if plan.cache.starts_with(&plan.output) {
        crate::corpus::own::claim(&plan.output, "corpus.output")?;
    } else {
        crate::corpus::own::claim_cache(&plan.cache)?;
    }
    pool.install(|| {
        if !input_ready(plan) {
            return Err(Error::input(
                plan.folder.display().to_string(),
                format!(
                    "the recipe's {:?} input is not generated yet, and a shard never generates it \
                     (its siblings would each do so): run `build-corpus train {} --if-missing` \
                     once first (the first job `build-corpus slurm` submits)",
                    plan.mode,
                    plan.recipe_path.display()
                ),
            ));
        }
        let all = discover(plan)?;
        let faces: Vec<FaceInput> = all
            .into_iter()
            .filter(|f| shard_of(&f.id, shard.count) == shard.index)
            .collect();
        let shared = Shared::load(plan, opts, &[], false)?;
        if !opts.quiet {
            eprintln!(
                "shard {shard}: {} of the scans in {} ({} threads), into the cache {}",
                faces.len(),
                plan.folder.display(),
                rayon::current_num_threads(),
                plan.cache.display()
            );
        }
        let records = shared.run(plan, &faces, opts);
        let mut summary = tally(&records);
        summary.shard = Some(shard);
        summary.warnings = shared.cache.warnings();
        summary.seconds = start.elapsed().as_secs_f64();
        Ok(summary)
    })
}

/// True when the recipe's input needs no generating: a folder of scans,
/// or generated input whose stamp is current.
pub fn input_ready(plan: &Plan) -> bool {
    match plan.mode {
        InputMode::Folder => true,
        InputMode::Synth => stamp_current(plan, "synth", &plan.synth),
        InputMode::Sfm => stamp_current(plan, "sfm", &plan.sfm),
        InputMode::Stress => stamp_current(plan, "stress", &plan.stress),
    }
}

/// The cache entries (stage folder and key) that the current faces of
/// `plan` use: every stage of every face as the build keys it, and, when
/// the build trains its landmark model, the training run's (whose features
/// are keyed without the model). Reads every scan (to hash it); with
/// generated input that is not there yet, an error (nothing would be kept).
pub fn cache_entries(plan: &Plan) -> Result<(BTreeSet<(String, StageKey)>, usize)> {
    if !input_ready(plan) {
        return Err(Error::input(
            plan.folder.display().to_string(),
            "the recipe's input is not generated, so its faces' cache entries cannot be told: \
             build it (or `build-corpus train RECIPE --if-missing`) first",
        ));
    }
    let faces = discover(plan)?;
    let (_, reference_key) = load_reference(&ReferenceParams::of(plan))?;
    let none = ModelInfo::none(plan);
    let trains = plan.detects() && plan.trained;
    let model = if trains && plan.model.is_file() {
        ModelInfo::load(plan, &plan.model)?
    } else {
        ModelInfo::none(plan)
    };
    let per_face: Vec<Result<Vec<(&'static str, StageKey)>>> = faces
        .par_iter()
        .map(|f| {
            let (src, _, lm, _, truth) = hash_inputs(f)?;
            let (src, lm, truth) = (StageKey(src), StageKey(lm), StageKey(truth));
            let mut e = stage_keys(plan, &src, &lm, &truth, &reference_key, &model).entries();
            if trains && split_of(&f.id, plan.split.seed, plan.split.test_fraction) == "train" {
                e.extend(stage_keys(plan, &src, &lm, &truth, &reference_key, &none).entries());
            }
            Ok(e)
        })
        .collect();
    let mut keep = BTreeSet::new();
    for e in per_face {
        // A scan that cannot be read has no entries.
        for (stage, key) in e.unwrap_or_default() {
            keep.insert((stage.to_string(), key));
        }
    }
    Ok((keep, faces.len()))
}

/// The error of a build that publishes nothing: `why`, then the rejected
/// faces with their stage codes and reasons (the first 20).
fn kept(plan: &Plan, why: String, rejected: &[(String, Rejection)]) -> Error {
    let mut m = why;
    for (id, r) in rejected.iter().take(20) {
        m.push_str(&format!("\n  rejected {id}: [{}] {r}", r.code.as_str()));
    }
    if rejected.len() > 20 {
        m.push_str(&format!("\n  ... and {} more", rejected.len() - 20));
    }
    m.push_str("\nnothing was published: the previous corpus (if any) was kept");
    Error::input(plan.output.display().to_string(), m)
}

/// The landmark model a build detects with (none when it does not): the
/// recipe's model file, trained first from the train split when it is not
/// there and `may_train` (a shard may not), and checked against the
/// reference and the recipe's expert rules.
fn build_model(
    plan: &Plan,
    opts: &BuildOptions,
    faces: &[FaceInput],
    reference: &Reference,
    reference_key: &StageKey,
    cache: &Cache,
    may_train: bool,
) -> Result<ModelInfo> {
    let say = |s: String| {
        if !opts.quiet {
            eprintln!("{s}");
        }
    };
    if !(plan.detects() && plan.trained) {
        return Ok(ModelInfo::none(plan));
    }
    if !plan.model.is_file() && plan.mode == InputMode::Stress {
        // Its faces are test faces: a benchmark never trains on them.
        return Err(Error::input(
            plan.model.display().to_string(),
            "the stress benchmark evaluates a trained model and never trains one: train it \
             first (for recipes/stress.toml: `build-corpus train recipes/sfm.toml`), or set \
             [landmarks] model to an existing model, or trained = false for the expert rules alone",
        ));
    }
    if !plan.model.is_file() {
        if !may_train {
            return Err(Error::input(
                plan.model.display().to_string(),
                format!(
                    "no landmark model here, and a shard never trains one (its siblings would each \
                     train it): train it once first with `build-corpus train {} --if-missing` (the \
                     first job `build-corpus slurm` submits)",
                    plan.recipe_path.display()
                ),
            ));
        }
        say(format!(
            "no landmark model at {}: training one from the train split",
            plan.model.display()
        ));
        let t = train_in_pool(plan, opts, faces, reference, reference_key, cache)?;
        say(t.summary());
    }
    let m = ModelInfo::load(plan, &plan.model)?;
    check_model_reference(m.model.as_ref(), &reference.landmarks, &plan.model)?;
    check_model_expert(m.model.as_ref(), &plan.expert, &plan.model)?;
    if let Some(tm) = &m.model {
        // The cross-validation folds may have been capped at the faces.
        let mut trained_with = tm.params.clone();
        trained_with.cv_folds = plan.train.cv_folds;
        if trained_with != plan.train {
            say(format!(
                "warning: the landmark model {} was trained with other [train] settings than \
                 the recipe's; it is used as it is: retrain it with `build-corpus train` (or \
                 delete it) to apply the recipe's",
                plan.model.display()
            ));
        }
    }
    Ok(m)
}

/// What every face of a build (or a shard) shares, loaded once.
struct Shared {
    reference: Reference,
    reference_key: StageKey,
    anchors: Vec<Anchor>,
    cache: Cache,
    model: ModelInfo,
}

impl Shared {
    /// The reference, its landmark anchors, the cache and the landmark
    /// model ([`build_model`]: trained from `faces` when missing and
    /// `may_train`).
    fn load(
        plan: &Plan,
        opts: &BuildOptions,
        faces: &[FaceInput],
        may_train: bool,
    ) -> Result<Self> {
        let (reference, reference_key) = load_reference(&ReferenceParams::of(plan))?;
        let anchors = crate::landmarks::anchor(&reference.landmarks, &reference.mesh)?;
        let cache = Cache::at(&plan.cache);
        let model = build_model(
            plan,
            opts,
            faces,
            &reference,
            &reference_key,
            &cache,
            may_train,
        )?;
        Ok(Shared {
            reference,
            reference_key,
            anchors,
            cache,
            model,
        })
    }

    /// `faces` through every stage ([`run_faces`]).
    fn run(&self, plan: &Plan, faces: &[FaceInput], opts: &BuildOptions) -> Vec<FaceRecord> {
        let ctx = Ctx {
            plan,
            cache: &self.cache,
            reference: &self.reference,
            reference_key: &self.reference_key,
            anchors: &self.anchors,
            model: &self.model,
            progress: &Progress::new(faces.len(), opts, "faces"),
        };
        run_faces(&ctx, faces, opts.quiet)
    }
}

/// Every face through [`run_face`], in parallel, with the progress display
/// (or, when stderr is not a terminal, one plain line per face).
fn run_faces(ctx: &Ctx, faces: &[FaceInput], quiet: bool) -> Vec<FaceRecord> {
    let pb = ctx.progress;
    let plain = !quiet && !std::io::stderr().is_terminal();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let records: Vec<FaceRecord> = faces
        .par_iter()
        .map(|f| {
            let r = run_face(ctx, f);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            let what = match (&r.outcome, r.computed.is_empty()) {
                (Err(_), _) => "rejected",
                (Ok(_), true) => "reused",
                (Ok(_), false) => "computed",
            };
            if plain {
                eprintln!("[{k}/{}] {} {what}", faces.len(), f.id);
            }
            pb.faces.set_message(format!("{} {what}", f.id));
            pb.face_done();
            pb.stage("", "idle");
            r
        })
        .collect();
    pb.finish();
    records
}

/// The counts, stage times, warnings and frames of a build's faces.
fn tally(records: &[FaceRecord]) -> BuildSummary {
    let mut summary = BuildSummary::default();
    for r in records {
        if !r.read_warnings.is_empty() {
            summary
                .read_warnings
                .push((r.input.id.clone(), r.read_warnings.clone()));
        }
        if let Some(f) = &r.frame {
            summary
                .frames
                .entry(f.axes())
                .or_default()
                .push(r.input.id.clone());
        }
        // A face counts as computed when any of its stages ran here
        // (accepted or rejected), else as reused.
        if r.computed.is_empty() {
            summary.reused += 1;
        } else {
            summary.computed += 1;
        }
        summary.cache_bytes += r.cache_bytes;
        match &r.outcome {
            Ok(_) => {
                summary.faces_ok += 1;
            }
            Err(e) => summary.rejected.push((r.input.id.clone(), e.clone())),
        }
        for st in &r.computed {
            let t = r.ms.iter().find(|t| t.stage == *st).map_or(0.0, |t| t.ms);
            *summary.stage_ms.entry(st.to_string()).or_insert(0.0) += t;
            *summary.stage_runs.entry(st.to_string()).or_insert(0) += 1;
        }
    }
    summary
}

fn build_in_pool(plan: &Plan, opts: &BuildOptions, start: Instant) -> Result<BuildSummary> {
    let say = |s: String| {
        if !opts.quiet {
            eprintln!("{s}");
        }
    };
    if let Some(m) = ensure_input(plan)? {
        say(m);
    }
    let faces = discover(plan)?;
    if faces.is_empty() {
        return Err(Error::input(
            plan.folder.display().to_string(),
            format!("no file matches input.glob = \"{}\"", plan.glob),
        ));
    }
    let shared = Shared::load(plan, opts, &faces, true)?;
    say(format!(
        "building {} {} from {} scans in {} ({} threads)",
        plan.name,
        plan.version,
        faces.len(),
        plan.folder.display(),
        rayon::current_num_threads()
    ));
    let records = shared.run(plan, &faces, opts);
    let mut summary = tally(&records);
    if let Some(n) = opts.merge {
        summary.missing = missing_by_shard(&records, n);
    }
    if summary.faces_ok == 0 {
        let why = format!(
            "no face was accepted: all {} scans were rejected",
            summary.rejected.len()
        );
        return Err(kept(plan, why, &summary.rejected));
    }
    if opts.strict && !summary.rejected.is_empty() {
        let why = format!(
            "{} scan(s) rejected and --strict is set",
            summary.rejected.len()
        );
        return Err(kept(plan, why, &summary.rejected));
    }
    say("writing the corpus".into());
    summary.model =
        crate::corpus::write_corpus(plan, &shared.cache, &shared.reference, &records)?.line();
    summary.warnings = shared.cache.warnings();
    summary
        .warnings
        .extend(shared.reference.prior.as_ref().and_then(|p| p.warning()));
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// For the merge of `count` shards: the faces this build had to compute,
/// by the shard that should have computed them (shards with none left out).
fn missing_by_shard(records: &[FaceRecord], count: u32) -> Vec<(u32, Vec<String>)> {
    let mut by: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    for r in records.iter().filter(|r| !r.computed.is_empty()) {
        by.entry(shard_of(&r.input.id, count))
            .or_default()
            .push(r.input.id.clone());
    }
    by.into_iter().collect()
}
