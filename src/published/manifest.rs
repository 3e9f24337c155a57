//! The release's manifests and how they are read: `manifest.json` of a
//! release folder ([`ReleaseManifest`]), its sealed part's
//! ([`SealedManifest`], `X.Y.Z.sealed/` beside `X.Y.Z/`), and the hash
//! helpers both use. The scorer ([`crate::score`]) reads releases through
//! this module alone; making and verifying them is [`crate::release`]'s and
//! [`verify`](fn@crate::release::verify)'s.

use crate::corpus::FileEntry;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The release manifest (`manifest.json` of a release folder).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ReleaseManifest {
    /// Always "facecorpus".
    pub tool: String,
    /// The tool version that made the release.
    pub tool_version: String,
    /// The tool version that built the corpus.
    pub corpus_tool_version: String,
    /// Corpus name.
    pub name: String,
    /// This release's version.
    pub version: String,
    /// The release it follows (the highest earlier version), if any.
    pub previous_version: Option<String>,
    /// blake3 of the previous release's `manifest.json` when this one was
    /// made, so that the releases form a chain `verify` can check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub previous_manifest_blake3: Option<String>,
    /// blake3 of the recipe file.
    pub recipe_blake3: String,
    /// blake3 of `corpus/manifest.json`.
    pub corpus_manifest_blake3: String,
    /// Registered faces.
    pub faces_ok: usize,
    /// Rejected faces.
    pub faces_rejected: usize,
    /// Vertices of the reference.
    pub reference_vertices: usize,
    /// The resolved parameters of every stage.
    pub parameters: serde_json::Value,
    /// Every file of the release except this manifest, sorted by path.
    pub files: Vec<FileEntry>,
    /// With `--withhold-test`: the files of the corpus and of `data/` that
    /// went to the sealed folder instead (the test split's registered
    /// shapes and landmarks), sorted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub withheld: Vec<String>,
    /// With `--withhold-test`: blake3 of the sealed folder's
    /// `manifest.json` ([`SealedManifest`]), so that a scorer can check it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sealed_manifest_blake3: Option<String>,
}

/// The manifest of a release's sealed folder (`<releases>/X.Y.Z.sealed/`),
/// the part of a release made with `--withhold-test` that is not published:
/// the test split's registered shapes and landmarks, which
/// `build-corpus score` reads to score submissions.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SealedManifest {
    /// Always "facecorpus".
    pub tool: String,
    /// Corpus name.
    pub name: String,
    /// The release's version.
    pub version: String,
    /// blake3 of the release's `corpus/manifest.json`.
    pub corpus_manifest_blake3: String,
    /// Every file of the sealed folder but this manifest, sorted by path
    /// (the same relative paths they have in an unsealed release).
    pub files: Vec<FileEntry>,
}

/// The suffix of a release's sealed folder: `X.Y.Z.sealed` beside `X.Y.Z`.
pub const SEALED_SUFFIX: &str = ".sealed";

/// The sealed folder beside the release folder `dir`.
pub fn sealed_dir(dir: &Path) -> PathBuf {
    let mut name = dir
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(SEALED_SUFFIX);
    dir.with_file_name(name)
}

/// The file beside a release's `manifest.json` holding the manifest's own
/// blake3 (hex and a newline), written last.
pub const MANIFEST_HASH_FILE: &str = "manifest.json.blake3";

/// blake3 and size of `path`, read in chunks.
pub(crate) fn hash_file(path: &Path) -> Result<(String, u64)> {
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((h.finalize().to_hex().to_string(), n))
}

/// Reads the manifest of the release in `dir`.
pub fn read_release_manifest(dir: &Path) -> Result<ReleaseManifest> {
    let p = dir.join("manifest.json");
    let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
    serde_json::from_slice(&bytes).map_err(|e| {
        Error::input(
            p.display().to_string(),
            format!("not a release manifest ({e}); is this a release folder made by build-corpus release?"),
        )
    })
}

/// Whether a manifest's relative path `rel` is absolute or steps out of
/// (or sideways in) its folder: anything but plain names.
pub(crate) fn leaves_folder(rel: &Path) -> bool {
    rel.is_absolute()
        || rel
            .components()
            .any(|c| !matches!(c, std::path::Component::Normal(_)))
}

/// Reads and checks the sealed folder of the release in `dir` against the
/// blake3 the release recorded: its manifest's hash, and every file it
/// lists. Returns the sealed manifest and its folder; an error names what
/// does not match.
pub fn read_sealed(dir: &Path, sealed: &Path, expected_blake3: &str) -> Result<SealedManifest> {
    let mp = sealed.join("manifest.json");
    let bytes = std::fs::read(&mp).map_err(|e| Error::io(&mp, e))?;
    let h = blake3::hash(&bytes).to_hex().to_string();
    if h != expected_blake3 {
        return Err(Error::input(
            mp.display().to_string(),
            format!(
                "has blake3 {h}, but the release {} recorded {expected_blake3}: this is not its sealed part, or it changed",
                dir.display()
            ),
        ));
    }
    let m: SealedManifest = serde_json::from_slice(&bytes).map_err(|e| {
        Error::input(
            mp.display().to_string(),
            format!("not a sealed manifest ({e})"),
        )
    })?;
    for f in &m.files {
        let p = sealed.join(&f.path);
        if leaves_folder(Path::new(&f.path)) {
            return Err(Error::input(
                mp.display().to_string(),
                format!(
                    "lists `{}`, a path outside the sealed folder; the manifest is damaged",
                    f.path
                ),
            ));
        }
        let (fh, n) = hash_file(&p)?;
        if fh != f.blake3 || n != f.size {
            return Err(Error::input(
                p.display().to_string(),
                format!(
                    "changed since the release ({n} bytes, blake3 {fh}; the sealed manifest says {} bytes, blake3 {})",
                    f.size, f.blake3
                ),
            ));
        }
    }
    Ok(m)
}
