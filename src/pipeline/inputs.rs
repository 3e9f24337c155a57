//! The build's inputs: the scans a recipe selects, their splits, hashes
//! and cache keys (with the trained model they depend on, [`ModelInfo`]),
//! and the generated inputs made on first use.

use super::stages::hash_file;
use crate::corpus::cache::StageKey;
use crate::corpus::record::{versions, FaceInput};
use crate::error::{Error, Result};
use crate::io;
use crate::landmarks::trained::TrainedModel;
use crate::recipe::{InputMode, Plan, DEFAULT_GLOB};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The split of face `id` under `seed`: stable when faces are added.
pub fn split_of(id: &str, seed: u64, test_fraction: f64) -> &'static str {
    let mut h = blake3::Hasher::new();
    h.update(&seed.to_le_bytes());
    h.update(id.as_bytes());
    let b = h.finalize();
    let mut x = [0u8; 8];
    x.copy_from_slice(&b.as_bytes()[..8]);
    let u = (u64::from_le_bytes(x) >> 11) as f64 / (1u64 << 53) as f64;
    if u < test_fraction {
        "test"
    } else {
        "train"
    }
}

/// Lists the scans the plan's folder and glob select, sorted by path.
///
/// Never taken as scans: the reference mesh and its landmarks, and every
/// file that is the landmark or truth file of a scan (by `input.landmarks`
/// and `input.truth`). With the default glob ([`DEFAULT_GLOB`]) only files
/// with a scan extension (`.txt`, `.bjut`, `.off` and its variants
/// `.coff`, `.noff`, `.cnoff`, `.stoff`, `.obj`, `.ply`, `.stl`, any
/// case) are scans, and a file `<stem>.<tag>.<ext>` beside a scan `<stem>.<ext>` is
/// that scan's companion (the generator's `<stem>.truth.off`), not a scan.
/// Symbolic links are followed; a match that is a folder or a broken link
/// is listed, so that the build rejects it by name instead of dropping it.
pub fn discover(plan: &Plan) -> Result<Vec<FaceInput>> {
    let glob = globset::Glob::new(&plan.glob)
        .map_err(|e| Error::setting("input.glob", e.to_string()))?
        .compile_matcher();
    if !plan.folder.is_dir() {
        return Err(Error::setting(
            plan.folder.display().to_string(),
            "the input folder does not exist; check input.folder in the recipe",
        ));
    }
    let default = plan.glob == DEFAULT_GLOB;
    let mut found = Vec::new();
    for entry in walkdir::WalkDir::new(&plan.folder).sort_by_file_name() {
        let entry =
            entry.map_err(|e| Error::input(plan.folder.display().to_string(), e.to_string()))?;
        if entry.depth() == 0 {
            continue;
        }
        let path = entry.path().to_path_buf();
        let rel = path
            .strip_prefix(&plan.folder)
            .unwrap_or(&path)
            .to_string_lossy()
            .replace('\\', "/");
        if !glob.is_match(&rel) {
            continue;
        }
        // A folder is listed (to be rejected by name) only when its name
        // has a scan extension.
        let scan_ext = io::Format::from_path(&path).is_some();
        if (entry.file_type().is_dir() || default) && !scan_ext {
            continue;
        }
        found.push((path, rel));
    }
    let same = |a: &Path, b: &Path| {
        a == b
            || matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y)
    };
    let stem_of = |p: &Path| {
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let companions = |p: &Path| {
        let stem = stem_of(p);
        let dir = p.parent().unwrap_or(Path::new(".")).to_path_buf();
        let lm = dir.join(plan.landmarks.replace("{stem}", &stem));
        let truth = plan
            .truth
            .as_ref()
            .map(|t| dir.join(t.replace("{stem}", &stem)));
        (dir, stem, lm, truth)
    };
    // Landmark and truth files of the candidates, and the bare stems of
    // candidates (`face_000` of `face_000.txt`) per folder.
    let mut taken: std::collections::BTreeSet<PathBuf> = std::collections::BTreeSet::new();
    let mut stems: std::collections::BTreeSet<(PathBuf, String)> = Default::default();
    for (p, _) in &found {
        let (dir, stem, lm, truth) = companions(p);
        taken.insert(lm);
        taken.extend(truth);
        if !stem.contains('.') {
            stems.insert((dir, stem));
        }
    }
    let mut out = Vec::new();
    for (path, rel) in found {
        if taken.contains(&path)
            || same(&path, &plan.reference_mesh)
            || same(&path, &plan.reference_landmarks)
        {
            continue;
        }
        let (dir, stem, lm, truth) = companions(&path);
        if lm == path {
            continue;
        }
        if default {
            if let Some((base, _)) = stem.split_once('.') {
                if stems.contains(&(dir.clone(), base.to_string())) {
                    continue;
                }
            }
        }
        let truth = truth.filter(|t| t.is_file());
        let id_rel = match rel.rfind('.') {
            Some(i) if !rel[i..].contains('/') => &rel[..i],
            _ => &rel[..],
        };
        out.push(FaceInput {
            id: id_rel.replace('/', "__"),
            rel,
            path,
            landmarks: lm,
            truth,
        });
    }
    Ok(out)
}

pub(super) struct Keys {
    pub(super) smooth: StageKey,
    pub(super) despike: StageKey,
    pub(super) face_check: Option<StageKey>,
    pub(super) features: Option<StageKey>,
    pub(super) landmarks: Option<StageKey>,
    pub(super) register: StageKey,
}

impl Keys {
    /// Every cache entry of the face: (stage folder, key).
    pub(super) fn entries(&self) -> Vec<(&'static str, StageKey)> {
        let mut v = vec![
            ("despike", self.despike.clone()),
            ("smooth", self.smooth.clone()),
        ];
        v.extend(self.face_check.clone().map(|k| ("face_check", k)));
        v.extend(self.features.clone().map(|k| ("features", k)));
        v.extend(self.landmarks.clone().map(|k| ("landmarks", k)));
        v.push(("register", self.register.clone()));
        v.push(("summary", self.register.clone()));
        v
    }
}

pub(super) fn stage_keys(
    plan: &Plan,
    src: &StageKey,
    lm: &StageKey,
    truth: &StageKey,
    reference: &StageKey,
    model: &ModelInfo,
) -> Keys {
    let fr = (plan.frame.rows, plan.frame.mm_per_unit);
    let ingest = StageKey::new(
        &[src, lm, truth],
        "ingest",
        versions::INGEST,
        &(plan.format, format!("{:?}", plan.read), fr),
    );
    let clean = StageKey::new(&[&ingest], "clean", versions::CLEAN, &plan.clean);
    let norm = StageKey::new(
        &[&clean],
        "normalise",
        versions::NORMALISE,
        &plan.frame_auto,
    );
    let despike = StageKey::new(&[&norm], "despike", versions::DESPIKE, &plan.despike);
    let smooth = StageKey::new(&[&despike], "smooth", versions::SMOOTH, &plan.smooth);
    let face_check = plan.face_check.enabled.then(|| {
        StageKey::new(
            &[&smooth],
            "face_check",
            versions::FACE_CHECK,
            &plan.face_check,
        )
    });
    let features = plan.features_used().then(|| {
        StageKey::new(
            &[&smooth],
            "features",
            versions::FEATURES,
            &(plan.features.params(), &model.hks_steps),
        )
    });
    let landmarks = match (&features, plan.detects()) {
        (Some(f), true) => Some(StageKey::new(
            &[f, reference, &model.key],
            "landmarks",
            versions::LANDMARKS,
            &(&plan.expert, plan.max_residual_mm),
        )),
        _ => None,
    };
    let mut up: Vec<&StageKey> = vec![&smooth, reference];
    if let Some(l) = &landmarks {
        up.push(l);
    }
    // A guided registration's key holds its model's hashes; without one
    // the key is what it always was.
    let prior = plan.register_prior.as_ref().map(|m| &m.blake3);
    let register = match (landmarks.is_some(), prior) {
        (true, None) => StageKey::new(
            &up,
            "register",
            versions::REGISTER,
            &(&plan.register, &plan.registration_landmarks),
        ),
        (false, None) => StageKey::new(&up, "register", versions::REGISTER, &plan.register),
        (true, Some(h)) => StageKey::new(
            &up,
            "register",
            versions::REGISTER,
            &(&plan.register, &plan.registration_landmarks, h),
        ),
        (false, Some(h)) => {
            StageKey::new(&up, "register", versions::REGISTER, &(&plan.register, h))
        }
    };
    Keys {
        smooth,
        despike,
        face_check,
        features,
        landmarks,
        register,
    }
}

/// Runs `generate` unless `<folder>/<name>.stamp` records this tool
/// version and these `settings`; then writes the stamp. True when it ran.
pub(super) fn generate_once(
    plan: &Plan,
    name: &str,
    settings: &impl Serialize,
    generate: impl FnOnce() -> Result<()>,
) -> Result<bool> {
    if stamp_current(plan, name, settings) {
        return Ok(false);
    }
    generate()?;
    io::write_atomic(&stamp_path(plan, name), stamp_text(settings).as_bytes())?;
    Ok(true)
}

pub(super) fn stamp_path(plan: &Plan, name: &str) -> PathBuf {
    plan.folder.join(format!("{name}.stamp"))
}

pub(super) fn stamp_text(settings: &impl Serialize) -> String {
    format!(
        "{}\n{}\n",
        env!("CARGO_PKG_VERSION"),
        serde_json::to_string(settings).unwrap_or_default()
    )
}

/// True when `<folder>/<name>.stamp` records this tool version and these
/// `settings`: the generated input is there.
pub(super) fn stamp_current(plan: &Plan, name: &str, settings: &impl Serialize) -> bool {
    std::fs::read_to_string(stamp_path(plan, name)).ok() == Some(stamp_text(settings))
}

/// Generates the synthetic input of a `mode = "synth"` recipe unless it is already there.
pub fn ensure_synth(plan: &Plan) -> Result<bool> {
    generate_once(plan, "synth", &plan.synth, || {
        let opts = crate::synth::SynthOptions {
            faces: plan.synth.faces,
            scan_vertices: plan.synth.scan_vertices,
            reference_vertices: plan.synth.reference_vertices,
            seed: plan.synth.seed,
            ..Default::default()
        };
        crate::synth::write_dataset(&plan.folder, &opts).map(|_| ())
    })
}

/// Generates the input of a `mode = "sfm"` recipe unless it is already there.
pub fn ensure_sfm(plan: &Plan) -> Result<bool> {
    generate_once(plan, "sfm", &plan.sfm, || {
        let model = crate::synth::sfm::SurreyModel::load(&plan.sfm.model)?;
        crate::synth::sfm::write_dataset(&model, &plan.folder, &plan.sfm).map(|_| ())
    })
}

/// Generates the faces of a `mode = "stress"` recipe unless they are already there.
pub fn ensure_stress(plan: &Plan) -> Result<bool> {
    generate_once(plan, "stress", &plan.stress, || {
        crate::synth::stress::write_dataset(&plan.folder, &plan.stress).map(|_| ())
    })
}

/// Generates the input of a `synth`, `sfm` or `stress` recipe when needed;
/// returns what it did, for the log.
pub fn ensure_input(plan: &Plan) -> Result<Option<String>> {
    Ok(match plan.mode {
        InputMode::Synth if ensure_synth(plan)? => Some(format!(
            "generated {} synthetic scans in {}",
            plan.synth.faces,
            plan.folder.display()
        )),
        InputMode::Sfm if ensure_sfm(plan)? => Some(format!(
            "re-scanned {} Surrey Face Model faces into {}",
            plan.sfm.faces,
            plan.folder.display()
        )),
        InputMode::Stress if ensure_stress(plan)? => Some(format!(
            "generated {} stress faces ({} variations) in {}",
            plan.stress.faces * plan.stress.variations().len(),
            plan.stress.variations().len(),
            plan.folder.display()
        )),
        _ => None,
    })
}

/// The inputs' hashes and bytes: (scan hash, scan bytes, landmark hash,
/// landmark file readable, truth hash).
pub(super) fn hash_inputs(face: &FaceInput) -> Result<(String, Vec<u8>, String, bool, String)> {
    if face.path.is_dir() {
        return Err(Error::input(
            face.path.display().to_string(),
            "not a file but a folder whose name matches input.glob: rename it, or narrow input.glob",
        ));
    }
    let (src_hash, scan_bytes) = hash_file(&face.path)?;
    let (lm_hash, lm_ok) = match hash_file(&face.landmarks) {
        Ok((h, _)) => (h, true),
        Err(_) => (String::new(), false),
    };
    let truth_hash = face
        .truth
        .as_ref()
        .and_then(|t| hash_file(t).ok())
        .map(|x| x.0)
        .unwrap_or_default();
    Ok((src_hash, scan_bytes, lm_hash, lm_ok, truth_hash))
}

/// The trained model a build detects with, and what its features keep.
#[derive(Debug, Clone)]
pub struct ModelInfo {
    /// The model (None: no detection, or expert rules only).
    pub model: Option<TrainedModel>,
    /// blake3 of the model file ("" without one).
    pub key: StageKey,
    /// The heat-kernel steps the features stage keeps.
    pub hks_steps: Vec<usize>,
}

impl ModelInfo {
    /// No model: file landmarks, or expert rules only.
    pub fn none(plan: &Plan) -> ModelInfo {
        ModelInfo {
            model: None,
            key: StageKey(String::new()),
            hks_steps: plan.hks_steps_used(None),
        }
    }

    /// The model in `path`.
    pub fn load(plan: &Plan, path: &Path) -> Result<ModelInfo> {
        let (hash, bytes) = hash_file(path)?;
        let model = TrainedModel::from_bytes(&bytes, path)?;
        let hks_steps = plan.hks_steps_used(Some(&model));
        Ok(ModelInfo {
            model: Some(model),
            key: StageKey(hash),
            hks_steps,
        })
    }
}
