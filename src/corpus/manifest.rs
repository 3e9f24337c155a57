//! The corpus manifest (`manifest.json`): every file the corpus lists with
//! its blake3 and size, the inputs, and the resolved parameters of every
//! stage with the stage versions, so that a release can tell whether a
//! corpus was built the way its recipe and this tool would build it now.

use super::record::versions;
use crate::error::{Error, Result};
use crate::recipe::{InputMode, Plan};
use serde::Serialize;
use std::path::Path;

/// One file in a manifest.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct FileEntry {
    /// Path relative to the corpus folder (for inputs: as given).
    pub path: String,
    /// Hex blake3.
    pub blake3: String,
    /// Size in bytes.
    pub size: u64,
}

/// The corpus manifest (`manifest.json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Manifest {
    /// Always "facecorpus".
    pub tool: String,
    /// The tool version that wrote the corpus.
    pub tool_version: String,
    /// Corpus name.
    pub name: String,
    /// Corpus version.
    pub version: String,
    /// blake3 of the recipe file.
    pub recipe_blake3: String,
    /// The registration preset and the resolved parameters.
    pub register_preset: String,
    /// Faces registered.
    pub faces_ok: usize,
    /// Faces rejected.
    pub faces_rejected: usize,
    /// Vertices of the reference.
    pub reference_vertices: usize,
    /// The resolved parameters of every stage and the stage versions ([`parameters`]).
    pub parameters: serde_json::Value,
    /// Every input: scans, landmark files, truth files, the reference.
    pub inputs: Vec<FileEntry>,
    /// Every output file.
    pub files: Vec<FileEntry>,
}

/// The manifest entry of the file `rel` under `root` (read whole and hashed).
pub(crate) fn entry(root: &Path, rel: &str) -> Result<FileEntry> {
    let p = root.join(rel);
    let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
    Ok(FileEntry {
        path: rel.to_string(),
        blake3: blake3::hash(&bytes).to_hex().to_string(),
        size: bytes.len() as u64,
    })
}

/// The resolved parameters of every stage and the stage versions: what
/// the corpus manifest records, so that a release can tell whether the
/// corpus was built the way the recipe and this tool would build it now.
pub fn parameters(plan: &Plan) -> Result<serde_json::Value> {
    let to = |v: serde_json::Result<serde_json::Value>| {
        v.map_err(|e| Error::output("parameters", e.to_string()))
    };
    let file_name = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let mut input = serde_json::json!({
        "mode": to(serde_json::to_value(plan.mode))?,
        "glob": plan.glob,
        "format": to(serde_json::to_value(plan.format))?,
        "landmarks": plan.landmarks,
        "truth": plan.truth,
        "index_base": to(serde_json::to_value(plan.read.index_base))?,
        "max_vertices": plan.read.max_vertices,
        "max_triangles": plan.read.max_triangles,
        "frame_rows": plan.frame.rows,
        "mm_per_unit": plan.frame.mm_per_unit,
    });
    if plan.frame_auto {
        input["frame"] = "auto".into();
    }
    if plan.mode == InputMode::Synth {
        input["synth"] = to(serde_json::to_value(&plan.synth))?;
    }
    if plan.mode == InputMode::Sfm {
        let mut sfm = to(serde_json::to_value(&plan.sfm))?;
        sfm["model"] = file_name(&plan.sfm.model).into();
        input["sfm"] = sfm;
    }
    if plan.mode == InputMode::Stress {
        let mut stress = to(serde_json::to_value(&plan.stress))?;
        stress["model"] = file_name(&plan.stress.model).into();
        input["stress"] = stress;
    }
    let mut out = serde_json::json!({
        "input": input,
        "reference": {
            "mesh": file_name(&plan.reference_mesh),
            "landmarks": file_name(&plan.reference_landmarks),
            "frame_rows": plan.reference_frame.rows,
            "mm_per_unit": plan.reference_frame.mm_per_unit,
        },
        "clean": to(serde_json::to_value(&plan.clean))?,
        "smooth": to(serde_json::to_value(plan.smooth))?,
        "despike": to(serde_json::to_value(plan.despike))?,
        "face_check": to(serde_json::to_value(plan.face_check))?,
        "landmarks": {
            "source": to(serde_json::to_value(plan.landmark_source))?,
            "trained": plan.trained,
            "model": file_name(&plan.model),
            "registration": to(serde_json::to_value(&plan.registration_landmarks))?,
            "max_residual_mm": plan.max_residual_mm,
            "expert": to(serde_json::to_value(plan.expert))?,
        },
        "train": to(serde_json::to_value(&plan.train))?,
        "features": to(serde_json::to_value(plan.features))?,
        "register": {
            "preset": plan.preset,
            "tps": to(serde_json::to_value(&plan.register.tps))?,
            "refit": to(serde_json::to_value(&plan.register.refit))?,
            "icp": to(serde_json::to_value(&plan.register.icp))?,
        },
        "split": to(serde_json::to_value(&plan.split))?,
        "gates": to(serde_json::to_value(&plan.gates))?,
        "model": to(serde_json::to_value(plan.shape_model))?,
        "stage_versions": {
            "ingest": versions::INGEST,
            "clean": versions::CLEAN,
            "normalise": versions::NORMALISE,
            "smooth": versions::SMOOTH,
            "despike": versions::DESPIKE,
            "features": versions::FEATURES,
            "landmarks": versions::LANDMARKS,
            "register": versions::REGISTER,
        },
    });
    // Only a guided build names its model: the parameters of every
    // other build stay as they were.
    if let Some(m) = &plan.register_prior {
        out["register"]["prior"] = serde_json::json!({
            "model": file_name(&m.path),
            "model_blake3": m.blake3.0,
            "description_blake3": m.blake3.1,
            "fit": to(serde_json::to_value(&plan.register.prior))?,
        });
    }
    Ok(out)
}
