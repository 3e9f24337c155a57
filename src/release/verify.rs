//! `build-corpus verify`: a release folder checked against its manifest
//! (every file, the manifest's own hash, the frozen corpus, the card's
//! figures, the sealed part and the previous release), with everything
//! found in one [`VerifyReport`].

use super::manifest::{
    hash_file, leaves_folder, read_release_manifest, read_sealed, sealed_dir, ReleaseManifest,
    MANIFEST_HASH_FILE,
};
use super::{parse_version, read, RELEASE_FILES};
use crate::corpus::FileEntry;
use crate::error::{Error, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A file whose size or hash differs from the manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    /// Path relative to the release folder.
    pub path: String,
    /// Size in the manifest.
    pub expected_size: u64,
    /// Size on disk.
    pub size: u64,
    /// blake3 in the manifest.
    pub expected_blake3: String,
    /// blake3 on disk.
    pub blake3: String,
}

/// What [`verify`] found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct VerifyReport {
    /// Files the manifest lists.
    pub files: usize,
    /// Listed files that are not there.
    pub missing: Vec<String>,
    /// Files that are there but not listed.
    pub extra: Vec<String>,
    /// Listed files whose size or blake3 differs.
    pub changed: Vec<Mismatch>,
    /// What is wrong with the manifest itself or the folder beyond single
    /// files: the manifest changed after the release (its sidecar hash),
    /// fields that contradict the frozen corpus, entries listed twice,
    /// symbolic links, corpus files or card figures the manifest lacks, a
    /// previous release changed since this one was made.
    pub problems: Vec<String>,
    /// blake3 of `manifest.json`: the release's identity, to cite and to
    /// check with `verify --manifest-blake3`.
    pub manifest_blake3: String,
    /// For a release with a withheld test split whose sealed folder is
    /// beside it: that folder (checked: its manifest's blake3 is the one
    /// the release recorded, and its files match that manifest).
    pub sealed: Option<PathBuf>,
}

impl VerifyReport {
    /// True when every listed file is there, unchanged, nothing else is,
    /// and the manifest itself holds.
    pub fn ok(&self) -> bool {
        self.missing.is_empty()
            && self.extra.is_empty()
            && self.changed.is_empty()
            && self.problems.is_empty()
    }
}

/// Checks the release in `dir` against its `manifest.json`: every listed
/// file must be there with its size and blake3, and no other file may be;
/// the manifest itself must match the hash written beside it
/// ([`MANIFEST_HASH_FILE`]), list no file twice, agree with the frozen
/// corpus's manifest (its hash, face counts, name and every file it
/// lists), list the files every release has and the figures its card
/// shows, and match the previous release's manifest hash when that
/// release is beside it; the folder may hold no symbolic link.
/// Fails only when the manifest cannot be read or names a path outside
/// the folder; everything else is in the report.
pub fn verify(dir: &Path) -> Result<VerifyReport> {
    let mpath = dir.join("manifest.json");
    let m = read_release_manifest(dir)?;
    let (manifest_blake3, _) = hash_file(&mpath)?;
    let mut r = VerifyReport {
        files: m.files.len(),
        manifest_blake3,
        ..Default::default()
    };
    check_manifest_hash(dir, &r.manifest_blake3.clone(), &mut r.problems);
    let mut listed: BTreeMap<String, &FileEntry> = BTreeMap::new();
    for f in &m.files {
        let rel = Path::new(&f.path);
        if leaves_folder(rel) {
            return Err(Error::input(
                mpath.display().to_string(),
                format!(
                    "lists `{}`, a path outside the release folder; the manifest is damaged",
                    f.path
                ),
            ));
        }
        if listed.insert(f.path.clone(), f).is_some() {
            r.problems
                .push(format!("{} is listed twice in manifest.json", f.path));
            continue;
        }
        let p = dir.join(rel);
        if let Some(link) = symlink_on_path(dir, rel) {
            r.problems.push(format!(
                "{} is reached through the symbolic link {link}; a release holds only plain files",
                f.path
            ));
            continue;
        }
        if !p.is_file() {
            r.missing.push(f.path.clone());
            continue;
        }
        let (h, n) = hash_file(&p)?;
        if h != f.blake3 || n != f.size {
            r.changed.push(Mismatch {
                path: f.path.clone(),
                expected_size: f.size,
                size: n,
                expected_blake3: f.blake3.clone(),
                blake3: h,
            });
        }
    }
    for e in walkdir::WalkDir::new(dir).min_depth(1).sort_by_file_name() {
        let Ok(e) = e else { continue };
        let rel = e
            .path()
            .strip_prefix(dir)
            .map(|p| p.to_string_lossy().replace('\\', "/"))
            .unwrap_or_default();
        if e.path_is_symlink() {
            let to = std::fs::read_link(e.path())
                .map(|t| t.display().to_string())
                .unwrap_or_default();
            r.problems.push(format!(
                "{rel} is a symbolic link (to {to}); a release holds only plain files"
            ));
        } else if e.file_type().is_file()
            && rel != "manifest.json"
            && rel != MANIFEST_HASH_FILE
            && !listed.contains_key(&rel)
        {
            r.extra.push(rel);
        }
    }
    for required in RELEASE_FILES {
        if !listed.contains_key(required) {
            r.problems.push(format!(
                "manifest.json does not list {required}, which every release has"
            ));
        }
    }
    check_against_corpus(dir, &m, &listed, &mut r.problems);
    r.sealed = check_sealed(dir, &m, &mut r.problems);
    check_card_figures(dir, &listed, &mut r.problems);
    check_previous(dir, &m, &mut r.problems);
    Ok(r)
}

/// The first symbolic link among the components of `rel` under `dir`.
fn symlink_on_path(dir: &Path, rel: &Path) -> Option<String> {
    let mut p = dir.to_path_buf();
    for c in rel.components() {
        p.push(c);
        if std::fs::symlink_metadata(&p).is_ok_and(|m| m.file_type().is_symlink()) {
            return Some(
                p.strip_prefix(dir)
                    .unwrap_or(&p)
                    .to_string_lossy()
                    .into_owned(),
            );
        }
    }
    None
}

/// The manifest's blake3 against the sidecar written with it.
fn check_manifest_hash(dir: &Path, actual: &str, problems: &mut Vec<String>) {
    match std::fs::read_to_string(dir.join(MANIFEST_HASH_FILE)) {
        Ok(t) if t.trim() == actual => {}
        Ok(t) => problems.push(format!(
            "manifest.json changed after the release was made: its blake3 is {actual}, {MANIFEST_HASH_FILE} says {}",
            t.trim()
        )),
        Err(_) => problems.push(format!(
            "{MANIFEST_HASH_FILE} is missing, so manifest.json itself cannot be checked (it was deleted, or the release predates it)"
        )),
    }
}

/// The release manifest's own fields and file list against the frozen
/// corpus's manifest (`corpus/manifest.json`).
fn check_against_corpus(
    dir: &Path,
    m: &ReleaseManifest,
    listed: &BTreeMap<String, &FileEntry>,
    problems: &mut Vec<String>,
) {
    let cdir = dir.join("corpus");
    let Ok((cm, ch)) = read::manifest(&cdir) else {
        problems.push("corpus/manifest.json cannot be read as a corpus manifest".into());
        return;
    };
    if ch != m.corpus_manifest_blake3 {
        problems.push(format!(
            "corpus_manifest_blake3 in manifest.json is {}, but corpus/manifest.json has blake3 {ch}",
            m.corpus_manifest_blake3
        ));
    }
    let fields = [
        ("faces_ok", m.faces_ok, cm.faces_ok),
        ("faces_rejected", m.faces_rejected, cm.faces_rejected),
        (
            "reference_vertices",
            m.reference_vertices,
            cm.reference_vertices,
        ),
    ];
    for (name, ours, theirs) in fields {
        if ours != theirs {
            problems.push(format!(
                "{name} in manifest.json is {ours}, but the frozen corpus's manifest says {theirs}"
            ));
        }
    }
    if m.name != cm.name {
        problems.push(format!(
            "name in manifest.json is `{}`, but the frozen corpus's is `{}`",
            m.name, cm.name
        ));
    }
    if let Some(folder) = dir.file_name().and_then(|n| n.to_str()) {
        if parse_version(folder).is_some() && folder != m.version {
            problems.push(format!(
                "version in manifest.json is {}, but the release folder is {folder}",
                m.version
            ));
        }
    }
    for f in &cm.files {
        let rel = format!("corpus/{}", f.path);
        if m.withheld.contains(&rel) {
            continue;
        }
        match listed.get(&rel) {
            None => problems.push(format!(
                "{rel} is in the frozen corpus's manifest but not in manifest.json"
            )),
            Some(e) if e.blake3 != f.blake3 || e.size != f.size => problems.push(format!(
                "{rel} has another blake3 or size in manifest.json than in the frozen corpus's manifest"
            )),
            Some(_) => {}
        }
    }
}

/// Every `figures/*.png` the data card shows must be listed.
fn check_card_figures(
    dir: &Path,
    listed: &BTreeMap<String, &FileEntry>,
    problems: &mut Vec<String>,
) {
    let Ok(card) = std::fs::read_to_string(dir.join("README.md")) else {
        return;
    };
    let mut seen: BTreeSet<&str> = BTreeSet::new();
    for (i, _) in card.match_indices("figures/") {
        let rest = &card[i..];
        let end = rest
            .find(|c: char| !(c.is_ascii_alphanumeric() || matches!(c, '/' | '_' | '-' | '.')))
            .unwrap_or(rest.len());
        let name = rest[..end].trim_end_matches('.');
        if name.ends_with(".png") && seen.insert(name) && !listed.contains_key(name) {
            problems.push(format!(
                "the data card shows {name}, which manifest.json does not list"
            ));
        }
    }
}

/// The sealed folder beside a release with a withheld test split, when it
/// is there: checked with [`read_sealed`], its withheld list against the
/// release's. Absent is not a problem (a published copy has no sealed part).
fn check_sealed(dir: &Path, m: &ReleaseManifest, problems: &mut Vec<String>) -> Option<PathBuf> {
    let h = m.sealed_manifest_blake3.as_ref()?;
    let sdir = sealed_dir(dir);
    if !sdir.is_dir() {
        return None;
    }
    match read_sealed(dir, &sdir, h) {
        Ok(sm) => {
            let listed: Vec<&String> = sm.files.iter().map(|f| &f.path).collect();
            if listed != m.withheld.iter().collect::<Vec<_>>() {
                problems.push(format!(
                    "the sealed folder {} lists other files than manifest.json's `withheld`",
                    sdir.display()
                ));
            }
            Some(sdir)
        }
        Err(e) => {
            problems.push(e.to_string());
            None
        }
    }
}

/// The previous release beside this one must still have the manifest
/// this release recorded.
fn check_previous(dir: &Path, m: &ReleaseManifest, problems: &mut Vec<String>) {
    let (Some(v), Some(h), Some(parent)) = (
        &m.previous_version,
        &m.previous_manifest_blake3,
        dir.parent(),
    ) else {
        return;
    };
    let p = parent.join(v).join("manifest.json");
    match hash_file(&p) {
        Ok((ph, _)) if &ph == h => {}
        Ok((ph, _)) => problems.push(format!(
            "the previous release {v} beside this one has manifest blake3 {ph}, but this release was made after one with {h}"
        )),
        Err(_) => {}
    }
}
