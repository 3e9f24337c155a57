//! Publishing a staged corpus all or nothing.
//!
//! The new corpus is complete in `<output>/.staging/` before anything in
//! the output folder changes. [`publish`] then checks that no file of the
//! new corpus would replace a file the last build did not write (the files
//! its `manifest.json` lists, with `manifest.json`, `build.json` and
//! `timings.parquet`), writes a journal (`.publish.json`, the list of new
//! files), moves every file of the old corpus aside into `.previous/`
//! (the manifest first), moves every new file in (the manifest last) and
//! then removes the journal: that removal is the commit. Only after it are
//! the old files in `.previous/` deleted, so the build deletes nothing but
//! files of its own last corpus.
//!
//! When a move fails (a read-only folder, a full disk), the moves done so
//! far are undone and the previous corpus stands as it was, byte for byte.
//! When the process dies in the middle, the journal remains, and
//! [`recover`] (called by the next build or release, under the folder's
//! lock) undoes the same way. User files in the output folder are never
//! moved, replaced or deleted.

use crate::error::{Error, Result};
use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};

/// The journal of a publish in progress.
pub const JOURNAL: &str = ".publish.json";

/// Where the old corpus waits while the new one is moved in.
pub const PREVIOUS: &str = ".previous";

/// The staging folder of a build.
pub const STAGING: &str = ".staging";

/// Files that belong to the corpus without being listed in its manifest.
const UNLISTED: [&str; 3] = ["manifest.json", "build.json", "timings.parquet"];

#[derive(serde::Serialize, serde::Deserialize)]
struct Journal {
    /// The new corpus's files, relative to the output folder.
    new: Vec<String>,
}

/// True for a relative path of plain names (no `..`, no root): a path a
/// manifest may name inside the output folder.
fn inside(rel: &str) -> bool {
    let p = Path::new(rel);
    !rel.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)))
}

/// The files of the corpus in `target` now (relative paths): those its
/// manifest lists and the unlisted `manifest.json`, `build.json` and
/// `timings.parquet`; empty when there is no corpus. Paths a tampered
/// manifest names outside the folder are not the build's, and are left out.
pub fn owned(target: &Path) -> Result<BTreeSet<String>> {
    let mpath = target.join("manifest.json");
    let text = match std::fs::read_to_string(&mpath) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeSet::new()),
        Err(e) => return Err(Error::io(&mpath, e)),
    };
    // Only the file list is read, so manifests of other tool versions do too.
    #[derive(serde::Deserialize)]
    struct Listed {
        path: String,
    }
    #[derive(serde::Deserialize)]
    struct Files {
        files: Vec<Listed>,
    }
    let m: Files = serde_json::from_str(&text).map_err(|e| {
        Error::output(
            mpath.display().to_string(),
            format!(
                "the corpus manifest does not read ({e}), so the build cannot tell which files \
                 of the folder are its own: restore manifest.json, or move the corpus files \
                 elsewhere and build again"
            ),
        )
    })?;
    let mut out: BTreeSet<String> = m
        .files
        .into_iter()
        .map(|f| f.path)
        .filter(|p| inside(p))
        .collect();
    for f in UNLISTED {
        if target.join(f).is_file() {
            out.insert(f.to_string());
        }
    }
    Ok(out)
}

fn rename(from: &Path, to: &Path) -> std::io::Result<()> {
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::rename(from, to)
}

/// Replaces the corpus in `target` by the one staged in `staging`, whose
/// files are `new` (relative paths; the manifest is moved in last). Either
/// the new corpus is in place afterwards, or (with an error) the previous
/// one is, unchanged.
pub fn publish(staging: &Path, target: &Path, new: &[String]) -> Result<()> {
    publish_with(staging, target, new, &mut |a, b| rename(a, b))
}

/// [`publish`] with the moves of files into place done by `mv` (the tests
/// inject failures through it).
fn publish_with(
    staging: &Path,
    target: &Path,
    new: &[String],
    mv: &mut dyn FnMut(&Path, &Path) -> std::io::Result<()>,
) -> Result<()> {
    let old = owned(target)?;
    for f in new {
        let to = target.join(f);
        if to.symlink_metadata().is_ok() && !old.contains(f) {
            return Err(Error::output(
                to.display().to_string(),
                format!(
                    "this file is in the way: the new corpus has a file {f}, but the file there \
                     is not one the last build wrote (its manifest does not list it), so the \
                     build will not replace it; move it elsewhere and build again (the previous \
                     corpus was kept)"
                ),
            ));
        }
        if !staging.join(f).is_file() {
            return Err(Error::output(
                staging.join(f).display().to_string(),
                "a file of the new corpus is missing from the staging folder; build again (the previous corpus was kept)",
            ));
        }
    }
    let prev = target.join(PREVIOUS);
    if prev.exists() {
        std::fs::remove_dir_all(&prev).map_err(|e| Error::io(&prev, e))?;
    }
    let journal = target.join(JOURNAL);
    let text = serde_json::to_string_pretty(&Journal { new: new.to_vec() })
        .map_err(|e| Error::output("publish journal", e.to_string()))?;
    crate::io::write_atomic(&journal, format!("{text}\n").as_bytes())?;

    // The old manifest goes first and the new one comes last, so a reader
    // never finds a manifest over a mix of files.
    let mut old_order = manifest_last(old.iter().collect());
    old_order.reverse();
    let new_order = manifest_last(new.iter().collect());
    let moved = (|| -> std::result::Result<(), (PathBuf, std::io::Error)> {
        for f in old_order {
            let from = target.join(f);
            if from.symlink_metadata().is_ok() {
                mv(&from, &prev.join(f)).map_err(|e| (from.clone(), e))?;
            }
        }
        for f in new_order {
            let to = target.join(f);
            mv(&staging.join(f), &to).map_err(|e| (to.clone(), e))?;
        }
        Ok(())
    })();
    match moved {
        Ok(()) => {
            std::fs::remove_file(&journal).map_err(|e| Error::io(&journal, e))?;
            let _ = std::fs::remove_dir_all(&prev);
            let _ = std::fs::remove_dir_all(staging);
            Ok(())
        }
        Err((path, e)) => {
            let undone = undo(target, staging, new);
            Err(Error::output(
                path.display().to_string(),
                match undone {
                    Ok(()) => format!(
                        "could not move the new corpus into place ({e}); nothing was changed, the previous corpus was kept: fix the cause (permissions, disk space) and build again"
                    ),
                    Err(u) => format!(
                        "could not move the new corpus into place ({e}), and putting the previous corpus back failed too ({u}); its files wait in {}: the next build puts them back",
                        prev.display()
                    ),
                },
            ))
        }
    }
}

/// `files` with `manifest.json` moved to the end.
fn manifest_last(files: Vec<&String>) -> Vec<&String> {
    let (m, mut rest): (Vec<&String>, Vec<&String>) =
        files.into_iter().partition(|f| *f == "manifest.json");
    rest.extend(m);
    rest
}

/// Undoes a publish that did not finish: new files back into `staging`,
/// the old ones back from `.previous/`, then the journal goes.
fn undo(target: &Path, staging: &Path, new: &[String]) -> Result<()> {
    for f in new {
        let (at, back) = (target.join(f), staging.join(f));
        if back.symlink_metadata().is_err() && at.symlink_metadata().is_ok() {
            rename(&at, &back).map_err(|e| Error::io(&at, e))?;
        }
    }
    let prev = target.join(PREVIOUS);
    if prev.is_dir() {
        let files: Vec<PathBuf> = walkdir::WalkDir::new(&prev)
            .into_iter()
            .flatten()
            .filter(|e| !e.file_type().is_dir())
            .map(|e| e.path().to_path_buf())
            .collect();
        for p in files {
            let rel = p.strip_prefix(&prev).unwrap_or(&p);
            let to = target.join(rel);
            rename(&p, &to).map_err(|e| Error::io(&to, e))?;
        }
        std::fs::remove_dir_all(&prev).map_err(|e| Error::io(&prev, e))?;
    }
    let journal = target.join(JOURNAL);
    match std::fs::remove_file(&journal) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(Error::io(&journal, e)),
    }
}

/// Puts the output folder `target` back in order after a publish that a
/// dead process left unfinished: with a journal, the previous corpus is
/// restored (true is returned); without one, the leftovers of a finished
/// publish (`.previous/`) go. Call it with the folder's lock held.
pub fn recover(target: &Path) -> Result<bool> {
    let journal = target.join(JOURNAL);
    let text = match std::fs::read_to_string(&journal) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let prev = target.join(PREVIOUS);
            if prev.exists() {
                std::fs::remove_dir_all(&prev).map_err(|e| Error::io(&prev, e))?;
            }
            return Ok(false);
        }
        Err(e) => return Err(Error::io(&journal, e)),
    };
    let j: Journal = serde_json::from_str(&text).map_err(|e| {
        Error::output(
            journal.display().to_string(),
            format!("the journal of an interrupted publish does not read ({e}); the previous corpus's files are in {}: move them back by hand, then delete the journal", target.join(PREVIOUS).display()),
        )
    })?;
    let new: Vec<String> = j.new.into_iter().filter(|f| inside(f)).collect();
    undo(target, &target.join(STAGING), &new)?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Every file under `dir` with its content.
    fn tree(dir: &Path) -> BTreeMap<String, String> {
        walkdir::WalkDir::new(dir)
            .into_iter()
            .flatten()
            .filter(|e| e.file_type().is_file())
            .map(|e| {
                (
                    e.path()
                        .strip_prefix(dir)
                        .unwrap()
                        .to_string_lossy()
                        .into_owned(),
                    std::fs::read_to_string(e.path()).unwrap(),
                )
            })
            .collect()
    }

    fn write(p: &Path, s: &str) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, s).unwrap();
    }

    fn manifest(files: &[&str]) -> String {
        let m = super::super::Manifest {
            tool: "facecorpus".into(),
            tool_version: "0".into(),
            name: "t".into(),
            version: "0.1.0".into(),
            recipe_blake3: String::new(),
            register_preset: String::new(),
            faces_ok: 1,
            faces_rejected: 0,
            reference_vertices: 0,
            parameters: serde_json::Value::Null,
            inputs: vec![],
            files: files
                .iter()
                .map(|f| super::super::FileEntry {
                    path: f.to_string(),
                    blake3: String::new(),
                    size: 0,
                })
                .collect(),
        };
        serde_json::to_string(&m).unwrap()
    }

    /// An old corpus (with a user's file and a tampered entry outside the
    /// folder) and a staged new one; returns (dir, target, staging, new).
    fn setup(name: &str) -> (PathBuf, PathBuf, PathBuf, Vec<String>) {
        let dir = std::env::temp_dir().join(format!("fc-publish-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (t, s) = (dir.join("out"), dir.join("out").join(STAGING));
        write(&dir.join("outside.txt"), "not the build's");
        for (f, c) in [
            ("meshes/a.off", "old a"),
            ("meshes/gone.off", "old gone"),
            ("faces.parquet", "old faces"),
            ("build.json", "old build"),
            ("meshes/mine.off", "the user's"),
            ("notes.md", "the user's notes"),
        ] {
            write(&t.join(f), c);
        }
        write(
            &t.join("manifest.json"),
            &manifest(&[
                "meshes/a.off",
                "meshes/gone.off",
                "faces.parquet",
                "../outside.txt",
            ]),
        );
        let new: Vec<String> = [
            "meshes/a.off",
            "meshes/b.off",
            "faces.parquet",
            "build.json",
            "manifest.json",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for f in &new {
            write(&s.join(f), &format!("new {f}"));
        }
        write(
            &s.join("manifest.json"),
            &manifest(&["meshes/a.off", "meshes/b.off", "faces.parquet"]),
        );
        (dir, t, s, new)
    }

    fn without_staging(t: &Path) -> BTreeMap<String, String> {
        tree(t)
            .into_iter()
            .filter(|(k, _)| !k.starts_with(STAGING))
            .collect()
    }

    #[test]
    fn a_publish_replaces_only_the_last_corpus() {
        let (dir, t, s, new) = setup("ok");
        publish(&s, &t, &new).unwrap();
        let got = tree(&t);
        assert_eq!(got["meshes/b.off"], "new meshes/b.off");
        assert_eq!(got["meshes/a.off"], "new meshes/a.off");
        assert_eq!(got["meshes/mine.off"], "the user's");
        assert_eq!(got["notes.md"], "the user's notes");
        assert!(!got.contains_key("meshes/gone.off"), "{got:?}");
        assert!(!t.join(PREVIOUS).exists() && !t.join(JOURNAL).exists() && !s.exists());
        assert_eq!(
            std::fs::read_to_string(dir.join("outside.txt")).unwrap(),
            "not the build's"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_failed_move_at_any_point_leaves_the_previous_corpus_whole() {
        let (dir, t, s, new) = setup("fail");
        let before = without_staging(&t);
        let staged = tree(&s);
        // 5 old files aside, 5 new ones in: fail at each of the 10 moves.
        for k in 0..10 {
            let mut n = 0;
            let e = publish_with(&s, &t, &new, &mut |a, b| {
                n += 1;
                if n > k {
                    Err(std::io::Error::other("injected failure"))
                } else {
                    rename(a, b)
                }
            })
            .unwrap_err()
            .to_string();
            assert!(
                e.contains("injected failure") && e.contains("previous corpus was kept"),
                "{e}"
            );
            assert_eq!(without_staging(&t), before, "failure at move {k}");
            assert_eq!(tree(&s), staged, "failure at move {k}");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_publish_killed_at_any_point_is_undone_by_recover() {
        for k in 0..10 {
            let (dir, t, s, new) = setup(&format!("kill{k}"));
            let before = without_staging(&t);
            let mut n = 0;
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                publish_with(&s, &t, &new, &mut |a, b| {
                    n += 1;
                    assert!(n <= k, "killed");
                    rename(a, b)
                })
            }));
            assert!(r.is_err());
            assert!(t.join(JOURNAL).exists());
            assert!(recover(&t).unwrap());
            assert_eq!(without_staging(&t), before, "killed at move {k}");
            assert!(!t.join(JOURNAL).exists() && !t.join(PREVIOUS).exists());
            // The next publish goes through.
            publish(&s, &t, &new).unwrap();
            assert_eq!(tree(&t)["meshes/b.off"], "new meshes/b.off");
            std::fs::remove_dir_all(dir).unwrap();
        }
    }

    #[test]
    fn a_user_file_in_the_way_stops_the_publish_before_any_move() {
        let (dir, t, s, mut new) = setup("way");
        write(&s.join("notes.md"), "new notes");
        new.push("notes.md".into());
        let before = without_staging(&t);
        let e = publish(&s, &t, &new).unwrap_err().to_string();
        assert!(e.contains("notes.md") && e.contains("move it"), "{e}");
        assert_eq!(without_staging(&t), before);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
