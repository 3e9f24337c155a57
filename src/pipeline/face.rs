//! One face through its stages: the build's shared context ([`Ctx`]), the
//! front of a face (prepare, despike, smooth, the face check, features;
//! also what training reads) and [`run_face`], the rest of its stages.

use super::inputs::{hash_inputs, split_of, stage_keys, Keys, ModelInfo};
use super::progress::Progress;
use super::stages::{
    despike_stage, face_check_verdict, features_stage, gate_reason, prepare, register_and_measure,
    smooth_stage, FaceCheckVerdict, IngestParams, Measured, PreparedScan,
};
use crate::corpus::cache::{Cache, StageKey};
use crate::corpus::record::{
    stage_time, FaceInput, FaceRecord, FaceSummary, FeatureArtefact, Rejection,
};
use crate::error::{Error, RejectCode, Result};
use crate::landmarks::detect::{self, FaceLandmarks};
use crate::landmarks::{Anchor, Landmarks};
use crate::recipe::Plan;
use crate::register::gates::{self, GateMetrics};
use crate::register::Reference;

/// What every face of a build shares.
pub(super) struct Ctx<'a> {
    pub(super) plan: &'a Plan,
    pub(super) cache: &'a Cache,
    pub(super) reference: &'a Reference,
    pub(super) reference_key: &'a StageKey,
    pub(super) anchors: &'a [Anchor],
    pub(super) model: &'a ModelInfo,
    pub(super) progress: &'a Progress,
}

/// The front of a face: the despiked scan and, when used, its features,
/// from the cache or computed (and cached).
pub(super) struct Front {
    pub(super) keys: Keys,
    pub(super) scan: PreparedScan,
    /// The face check's wall time, when it ran (in this build or an earlier one).
    pub(super) face_check_ms: Option<f64>,
    pub(super) features: Option<FeatureArtefact>,
}

pub(super) fn front(
    ctx: &Ctx,
    face: &FaceInput,
    hashes: (&str, &str, &str),
    scan_bytes: &[u8],
    lm_ok: bool,
    computed: &mut Vec<&'static str>,
) -> Result<Front> {
    let (plan, cache) = (ctx.plan, ctx.cache);
    let keys = stage_keys(
        plan,
        &StageKey(hashes.0.into()),
        &StageKey(hashes.1.into()),
        &StageKey(hashes.2.into()),
        ctx.reference_key,
        ctx.model,
    );
    let scan = match cache.get::<PreparedScan>("smooth", &keys.smooth) {
        Some(p) => p,
        None => {
            let despiked = match cache.get::<PreparedScan>("despike", &keys.despike) {
                Some(p) => p,
                None => {
                    ctx.progress
                        .stage(&face.id, "ingest, clean, normalise, despike");
                    let n_ref = ctx.reference.mesh.n_vertices();
                    // A scan that fails here was read (and refused) in
                    // this build: it counts as computed.
                    let p = prepare(&IngestParams::of(plan), face, scan_bytes, lm_ok, n_ref)
                        .inspect_err(|_| {
                            computed.push("ingest");
                        })?;
                    let p = despike_stage(p, &plan.despike);
                    computed.extend(["ingest", "clean", "normalise", "despike"]);
                    cache
                        .put("despike", &keys.despike, &p)
                        .map_err(|e| e.at_stage(RejectCode::Cache))?;
                    p
                }
            };
            ctx.progress.stage(&face.id, "smooth");
            let p = smooth_stage(despiked, &plan.smooth);
            computed.push("smooth");
            cache
                .put("smooth", &keys.smooth, &p)
                .map_err(|e| e.at_stage(RejectCode::Cache))?;
            p
        }
    };
    let verdict = match &keys.face_check {
        Some(k) => Some(match cache.get::<FaceCheckVerdict>("face_check", k) {
            Some(v) => v,
            None => {
                ctx.progress.stage(&face.id, "face check");
                let v = face_check_verdict(&scan, &plan.face_check);
                computed.push("face_check");
                cache
                    .put("face_check", k, &v)
                    .map_err(|e| e.at_stage(RejectCode::Cache))?;
                v
            }
        }),
        None => None,
    };
    if let Some(why) = verdict.as_ref().and_then(|v| v.reason.clone()) {
        return Err(
            Error::input(face.path.display().to_string(), why).at_stage(RejectCode::FaceCheck)
        );
    }
    let features = match &keys.features {
        Some(fk) => Some(match cache.get::<FeatureArtefact>("features", fk) {
            Some(a) => a,
            None => {
                ctx.progress.stage(&face.id, "features");
                computed.push("features");
                let a = features_stage(
                    &scan,
                    &plan.features.params(),
                    &ctx.model.hks_steps,
                    &face.path,
                )
                .map_err(|e| e.at_stage(RejectCode::Features))?;
                cache
                    .put("features", fk, &a)
                    .map_err(|e| e.at_stage(RejectCode::Cache))?;
                a
            }
        }),
        None => None,
    };
    Ok(Front {
        keys,
        scan,
        face_check_ms: verdict.map(|v| v.ms),
        features,
    })
}

/// Processes one face through every stage, using the cache.
pub(super) fn run_face(ctx: &Ctx, face: &FaceInput) -> FaceRecord {
    let (plan, cache) = (ctx.plan, ctx.cache);
    let mut rec = FaceRecord {
        input: face.clone(),
        source_blake3: String::new(),
        landmarks_blake3: String::new(),
        split: split_of(&face.id, plan.split.seed, plan.split.test_fraction),
        outcome: Err(Rejection::new(RejectCode::Read, "not processed")),
        computed: Vec::new(),
        features_key: None,
        detected: None,
        file_landmarks: Landmarks::new(),
        ms: Vec::new(),
        read_warnings: Vec::new(),
        frame: None,
        gates: None,
        cache_bytes: 0,
    };
    let mut entries: Vec<(&'static str, StageKey)> = Vec::new();
    ctx.progress.stage(&face.id, "hashing inputs");
    let outcome = face_outcome(ctx, face, &mut rec, &mut entries);
    rec.outcome = outcome;
    rec.cache_bytes = entries.iter().map(|(st, k)| cache.size(st, k)).sum();
    rec
}

/// Everything after the inputs' hashes for one face: the front stages,
/// the landmarks and the registration, recording in `rec` what ran, its
/// times and what it found (`entries`: the cache entries the face uses);
/// the face's key and summary, or why it is rejected.
fn face_outcome(
    ctx: &Ctx,
    face: &FaceInput,
    rec: &mut FaceRecord,
    entries: &mut Vec<(&'static str, StageKey)>,
) -> std::result::Result<(StageKey, FaceSummary), Rejection> {
    let (src_hash, scan_bytes, lm_hash, lm_ok, truth_hash) = hash_inputs(face).map_err(|e| {
        rec.computed.push("ingest");
        Rejection::of(e, RejectCode::Read)
    })?;
    rec.source_blake3 = src_hash.clone();
    rec.landmarks_blake3 = lm_hash.clone();
    let fr = front(
        ctx,
        face,
        (&src_hash, &lm_hash, &truth_hash),
        &scan_bytes,
        lm_ok,
        &mut rec.computed,
    )
    .map_err(|e| Rejection::of(e, RejectCode::Read))?;
    *entries = fr.keys.entries();
    rec.ms.extend(fr.scan.ms.iter().cloned());
    rec.ms
        .extend(fr.face_check_ms.map(|ms| stage_time("face_check", ms)));
    rec.file_landmarks = fr.scan.landmarks.clone();
    rec.read_warnings = fr.scan.read_warnings.clone();
    rec.frame = fr.scan.frame;
    if let (Some(fk), Some(a)) = (&fr.keys.features, &fr.features) {
        rec.ms.push(stage_time("features", a.ms));
        rec.features_key = Some(fk.clone());
    }
    if let (Some(lk), Some(a)) = (&fr.keys.landmarks, &fr.features) {
        let found = cached_landmarks(ctx, face, &fr, lk, a, &mut rec.computed)?;
        rec.ms
            .push(stage_time("landmarks", found.ms_expert + found.ms_trained));
        rec.detected = Some(found);
    }
    if let Some(d) = &rec.detected {
        if !d.problems.is_empty() {
            return Err(Rejection::new(
                RejectCode::LandmarkSanity,
                format!(
                    "{}: the detected landmarks fail the sanity check: {}",
                    face.path.display(),
                    d.problems.join("; ")
                ),
            ));
        }
    }
    registered(ctx, face, &fr, rec)
}

/// The landmarks of the face `fr` (features `a`), detected or from the
/// cache (key `lk`).
fn cached_landmarks(
    ctx: &Ctx,
    face: &FaceInput,
    fr: &Front,
    lk: &StageKey,
    a: &FeatureArtefact,
    computed: &mut Vec<&'static str>,
) -> std::result::Result<FaceLandmarks, Rejection> {
    match ctx.cache.get::<FaceLandmarks>("landmarks", lk) {
        Some(f) => Ok(f),
        None => {
            ctx.progress.stage(&face.id, "landmarks");
            computed.push("landmarks");
            let feats = a.features.expand();
            let model = ctx
                .model
                .model
                .as_ref()
                .map(|m| (m, &ctx.reference.landmarks));
            let f = detect::detect_face(
                &fr.scan.mesh,
                &feats,
                fr.scan.mm_per_unit,
                &ctx.plan.expert,
                model,
                Some((&ctx.reference.landmarks, ctx.plan.max_residual_mm)),
            )
            .map_err(|e| {
                Rejection::new(
                    RejectCode::Landmarks,
                    format!("{}: landmarks: {e}", face.path.display()),
                )
            })?;
            ctx.cache
                .put("landmarks", lk, &f)
                .map_err(|e| Rejection::of(e, RejectCode::Cache))?;
            Ok(f)
        }
    }
}

/// The registration of the face `fr`, from the cache or computed, judged
/// by the recipe's gates.
fn registered(
    ctx: &Ctx,
    face: &FaceInput,
    fr: &Front,
    rec: &mut FaceRecord,
) -> std::result::Result<(StageKey, FaceSummary), Rejection> {
    let (plan, cache) = (ctx.plan, ctx.cache);
    let keys = &fr.keys;
    // The gates are judged on every build (their thresholds are not
    // part of the cache key): a face the recipe's gates reject is
    // never published, cached or not.
    let judge = |summary: FaceSummary, seen: &mut Option<(GateMetrics, Vec<String>)>| {
        let failures = gates::check(&summary.gates, &plan.gates);
        *seen = Some((summary.gates, failures.clone()));
        if failures.is_empty() {
            Ok((keys.register.clone(), summary))
        } else {
            Err(Rejection::new(
                RejectCode::Gates,
                gate_reason(&face.path, &failures),
            ))
        }
    };
    if let Some(r) = cache.get::<FaceSummary>("summary", &keys.register) {
        if cache.contains("register", &keys.register) {
            rec.ms.extend(r.ms.iter().cloned());
            return judge(r, &mut rec.gates);
        }
    }
    ctx.progress.stage(&face.id, "register, measure");
    rec.computed.push("tps");
    let measured = register_and_measure(
        &plan.register,
        &plan.gates,
        ctx.reference,
        ctx.anchors,
        &fr.scan,
        rec.detected.as_ref(),
        rec.detected
            .as_ref()
            .map(|_| plan.registration_landmarks.as_slice()),
        &face.path,
    )
    .map_err(|e| Rejection::of(e, RejectCode::Registration))?;
    let result = match measured {
        Measured::Face(r) => r,
        Measured::Refused(m, failures) => {
            rec.gates = Some((m, failures.clone()));
            return Err(Rejection::new(
                RejectCode::Gates,
                gate_reason(&face.path, &failures),
            ));
        }
    };
    rec.computed.extend(["refit", "icp", "measure"]);
    if ctx.reference.prior.is_some() {
        rec.computed.push("prior");
    }
    cache
        .put("register", &keys.register, &result.shape)
        .and_then(|_| cache.put("summary", &keys.register, &result.summary))
        .map_err(|e| Rejection::of(e, RejectCode::Cache))?;
    rec.ms.extend(result.summary.ms.iter().cloned());
    judge(result.summary, &mut rec.gates)
}

/// A training face's scan, features and (with detected control) expert
/// landmarks, or why it was skipped.
pub(super) type TrainInput = std::result::Result<
    (
        PreparedScan,
        crate::geometry::features::VertexFeatures,
        Option<Landmarks>,
    ),
    String,
>;
