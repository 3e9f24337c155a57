//! The content-addressed stage cache.
//!
//! Every stage of every face has a key: blake3 over the upstream key, the
//! stage name, the stage's canonical parameters (serialised to JSON with
//! sorted fields) and a stage version that is bumped when the stage's code
//! changes its output ([`StageKey`]). Artefacts live in
//! `<cache>/<stage>/<key>.bin` (`<cache>` is `<output>/.cache` unless the
//! recipe's `corpus.cache` names another folder), serialised with postcard
//! (a stable, little-endian binary encoding) and written atomically.
//!
//! Many writers may share one cache (the shards of a cluster build,
//! `docs/scaling.md`): an entry's name is its content key, so two writers
//! of one entry write the same bytes, each through its own temporary file
//! renamed into place; a reader sees a whole entry or none.
//! [`Cache::collect`] removes the entries no current face uses.
//!
//! An entry is checked on every read: it starts with a magic tag and the
//! blake3 of the payload that follows ([`encode`]), so a flipped bit, a
//! truncated file or a file from another tool is never decoded into a
//! published face. A missing entry is simply recomputed; a damaged one
//! (hash mismatch, wrong length, undecodable payload) is recomputed too,
//! and noted in [`Cache::warnings`] so that the build can say so. Entries
//! written before the check existed (no magic tag) are recomputed quietly.

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The first bytes of every cache entry (format version 1).
pub const MAGIC: &[u8; 8] = b"fccache1";

/// A stage's content key (hex blake3).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StageKey(pub String);

impl StageKey {
    /// The key of `stage` at `version` with parameters `params`, downstream of `upstream`.
    pub fn new<P: Serialize>(
        upstream: &[&StageKey],
        stage: &str,
        version: u32,
        params: &P,
    ) -> Self {
        let mut h = blake3::Hasher::new();
        for u in upstream {
            h.update(u.0.as_bytes());
            h.update(b"\0");
        }
        h.update(stage.as_bytes());
        h.update(b"\0");
        h.update(&version.to_le_bytes());
        // serde_json writes struct fields in declaration order, which is
        // stable for a given stage version.
        let json = serde_json::to_vec(params).unwrap_or_default();
        h.update(&json);
        StageKey(h.finalize().to_hex().to_string())
    }

    /// A key from raw bytes (a source file's hash).
    pub fn of_bytes(label: &str, bytes: &[u8]) -> Self {
        let mut h = blake3::Hasher::new();
        h.update(label.as_bytes());
        h.update(b"\0");
        h.update(bytes);
        StageKey(h.finalize().to_hex().to_string())
    }
}

/// The on-disk cache of one corpus.
#[derive(Debug, Clone)]
pub struct Cache {
    root: PathBuf,
    damaged: Arc<Mutex<Vec<String>>>,
}

/// Why an entry could not be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Damage {
    /// No magic tag: an entry of an older facecorpus (recomputed quietly).
    OldFormat,
    /// Shorter than its header.
    Truncated,
    /// The payload's blake3 differs from the one in the header.
    HashMismatch,
    /// The payload has the right hash but does not decode (a stage version
    /// that was not bumped).
    Undecodable(String),
}

/// An entry's bytes: [`MAGIC`], the payload's blake3 (32 bytes), the payload.
pub fn encode(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(MAGIC.len() + 32 + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(blake3::hash(payload).as_bytes());
    out.extend_from_slice(payload);
    out
}

/// The payload of an entry's bytes, after checking its tag and hash.
pub fn decode(bytes: &[u8]) -> std::result::Result<&[u8], Damage> {
    let Some(rest) = bytes.strip_prefix(MAGIC.as_slice()) else {
        return Err(Damage::OldFormat);
    };
    if rest.len() < 32 {
        return Err(Damage::Truncated);
    }
    let (hash, payload) = rest.split_at(32);
    if blake3::hash(payload).as_bytes() != hash {
        return Err(Damage::HashMismatch);
    }
    Ok(payload)
}

impl Cache {
    /// The cache in the folder `root` (a plan's `cache`).
    pub fn at(root: &Path) -> Self {
        Cache {
            root: root.to_path_buf(),
            damaged: Arc::default(),
        }
    }

    /// The cache's folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The size in bytes of the entry of `stage` under `key` (0 when absent).
    pub fn size(&self, stage: &str, key: &StageKey) -> u64 {
        std::fs::metadata(self.path(stage, key)).map_or(0, |m| m.len())
    }

    fn path(&self, stage: &str, key: &StageKey) -> PathBuf {
        self.root.join(stage).join(format!("{}.bin", key.0))
    }

    /// The artefact of `stage` under `key`, if present and intact. A
    /// damaged entry reads as absent (so it is recomputed) and is noted in
    /// [`Cache::warnings`].
    pub fn get<T: DeserializeOwned>(&self, stage: &str, key: &StageKey) -> Option<T> {
        let (path, bytes) = self.read_checked(stage, key)?;
        match postcard::from_bytes(&bytes[MAGIC.len() + 32..]) {
            Ok(v) => Some(v),
            Err(e) => {
                self.note(&path, &Damage::Undecodable(e.to_string()));
                None
            }
        }
    }

    /// True when an intact entry for `stage` under `key` exists (its tag
    /// and hash are checked, a damaged one noted; the payload is not decoded).
    pub fn contains(&self, stage: &str, key: &StageKey) -> bool {
        self.read_checked(stage, key).is_some()
    }

    /// The entry's path and bytes when it exists and its tag and hash hold.
    fn read_checked(&self, stage: &str, key: &StageKey) -> Option<(PathBuf, Vec<u8>)> {
        let path = self.path(stage, key);
        let bytes = std::fs::read(&path).ok()?;
        match decode(&bytes) {
            Ok(_) => Some((path, bytes)),
            Err(d) => {
                self.note(&path, &d);
                None
            }
        }
    }

    fn note(&self, path: &Path, damage: &Damage) {
        let why = match damage {
            Damage::OldFormat => return,
            Damage::Truncated => "it is shorter than its header".to_string(),
            Damage::HashMismatch => {
                "its content does not match the blake3 it was written with".to_string()
            }
            Damage::Undecodable(e) => format!("it does not decode ({e})"),
        };
        if let Ok(mut w) = self.damaged.lock() {
            w.push(format!(
                "cache entry {} is damaged ({why}); recomputed",
                path.display()
            ));
        }
    }

    /// Stores the artefact of `stage` under `key`.
    pub fn put<T: Serialize>(&self, stage: &str, key: &StageKey, value: &T) -> Result<()> {
        let bytes = postcard::to_stdvec(value)
            .map_err(|e| Error::output("cache", format!("cannot serialise {stage}: {e}")))?;
        crate::io::write_atomic(&self.path(stage, key), &encode(&bytes))
    }

    /// Removes every entry that `keep` does not name (stage and key), and
    /// only entries: a file is removed when it lies in a stage folder, is
    /// named `<64 hex digits>.bin` and starts with [`MAGIC`] (or is a
    /// temporary file of an unfinished write older than `stale_before`);
    /// anything else in the folder is left alone and counted. With
    /// `dry_run`, nothing is removed and the same counts are returned.
    pub fn collect(
        &self,
        keep: &std::collections::BTreeSet<(String, StageKey)>,
        stale_before: std::time::SystemTime,
        dry_run: bool,
    ) -> Result<Collected> {
        let mut c = Collected::default();
        let stages = match std::fs::read_dir(&self.root) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(c),
            Err(e) => return Err(Error::io(&self.root, e)),
        };
        let mut stage_dirs: Vec<PathBuf> = stages
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
            .map(|e| e.path())
            .collect();
        stage_dirs.sort();
        for dir in stage_dirs {
            let stage = dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let mut files: Vec<_> = std::fs::read_dir(&dir)
                .map_err(|e| Error::io(&dir, e))?
                .flatten()
                .collect();
            files.sort_by_key(|e| e.file_name());
            for e in files {
                let name = e.file_name().to_string_lossy().into_owned();
                let Ok(meta) = e.metadata() else { continue };
                if !meta.is_file() {
                    c.foreign += 1;
                    continue;
                }
                let len = meta.len();
                let entry_key = name
                    .strip_suffix(".bin")
                    .filter(|k| k.len() == 64 && k.bytes().all(|b| b.is_ascii_hexdigit()));
                let remove = match entry_key {
                    Some(k) => {
                        if keep.contains(&(stage.clone(), StageKey(k.to_string()))) {
                            c.kept += 1;
                            c.kept_bytes += len;
                            false
                        } else if starts_with_magic(&e.path()) {
                            true
                        } else {
                            c.foreign += 1;
                            false
                        }
                    }
                    None => {
                        let stale = name.starts_with('.')
                            && name.contains(".tmp")
                            && meta.modified().is_ok_and(|t| t < stale_before);
                        if !stale {
                            c.foreign += 1;
                        }
                        stale
                    }
                };
                if remove {
                    if !dry_run {
                        std::fs::remove_file(e.path()).map_err(|er| Error::io(&e.path(), er))?;
                    }
                    c.removed += 1;
                    c.removed_bytes += len;
                }
            }
        }
        Ok(c)
    }

    /// The damaged entries met so far (each once per read), as messages.
    pub fn warnings(&self) -> Vec<String> {
        self.damaged.lock().map(|w| w.clone()).unwrap_or_default()
    }
}

/// What [`Cache::collect`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Collected {
    /// Entries kept (a current face uses them).
    pub kept: usize,
    /// Their bytes.
    pub kept_bytes: u64,
    /// Entries (and stale temporary files) removed.
    pub removed: usize,
    /// Their bytes.
    pub removed_bytes: u64,
    /// Files and folders in the cache that are not entries (left alone).
    pub foreign: usize,
}

/// True when the file at `path` starts with [`MAGIC`].
fn starts_with_magic(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head == MAGIC
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_change_with_every_ingredient() {
        let up = StageKey::of_bytes("src", b"abc");
        let k = StageKey::new(&[&up], "smooth", 1, &(10, 0.5));
        assert_eq!(k, StageKey::new(&[&up], "smooth", 1, &(10, 0.5)));
        assert_ne!(k, StageKey::new(&[&up], "smooth", 2, &(10, 0.5)));
        assert_ne!(k, StageKey::new(&[&up], "smooth", 1, &(11, 0.5)));
        assert_ne!(k, StageKey::new(&[&up], "clean", 1, &(10, 0.5)));
        let up2 = StageKey::of_bytes("src", b"abd");
        assert_ne!(k, StageKey::new(&[&up2], "smooth", 1, &(10, 0.5)));
    }

    #[test]
    fn put_then_get_round_trips() {
        let dir = std::env::temp_dir().join(format!("fc-cache-{}", std::process::id()));
        let c = Cache::at(&dir.join(".cache"));
        let k = StageKey::of_bytes("x", b"1");
        c.put("s", &k, &vec![1.5f64, -2.0]).unwrap();
        assert_eq!(c.get::<Vec<f64>>("s", &k), Some(vec![1.5, -2.0]));
        assert_eq!(c.get::<Vec<f64>>("s", &StageKey::of_bytes("x", b"2")), None);
        assert!(c.warnings().is_empty());
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn damaged_entries_read_as_absent_and_are_reported() {
        let dir = std::env::temp_dir().join(format!("fc-cache-damage-{}", std::process::id()));
        let c = Cache::at(&dir.join(".cache"));
        let k = StageKey::of_bytes("x", b"1");
        let value = vec![3.25f64; 8];
        c.put("s", &k, &value).unwrap();
        let path = c.path("s", &k);
        let good = std::fs::read(&path).unwrap();
        assert!(c.contains("s", &k));
        // One flipped bit anywhere in the payload, or in the stored hash.
        for at in [MAGIC.len() + 3, good.len() - 1] {
            let mut bad = good.clone();
            bad[at] ^= 0x10;
            std::fs::write(&path, &bad).unwrap();
            assert_eq!(c.get::<Vec<f64>>("s", &k), None, "flip at byte {at}");
        }
        // Truncated to less than the header.
        std::fs::write(&path, &good[..20]).unwrap();
        assert!(!c.contains("s", &k));
        let w = c.warnings();
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w[0].contains("does not match the blake3"), "{}", w[0]);
        assert!(w[2].contains("shorter than its header"), "{}", w[2]);
        // An entry of the old format (bare postcard) is recomputed quietly.
        std::fs::write(&path, postcard::to_stdvec(&value).unwrap()).unwrap();
        assert_eq!(c.get::<Vec<f64>>("s", &k), None);
        assert_eq!(c.warnings().len(), 3);
        // Rewritten, it reads again.
        c.put("s", &k, &value).unwrap();
        assert_eq!(c.get::<Vec<f64>>("s", &k), Some(value));
        std::fs::remove_dir_all(dir).ok();
    }
}
