//! What a recipe may point at: an output folder that is the corpus's own
//! (not the scans, the reference, the recipe's folder or a folder of other
//! files) and a cache folder of its own.

use crate::error::{Error, Location, Result};
use std::path::{Path, PathBuf};

/// `path` made absolute and free of `.`, `..` and symbolic links, also
/// when its last components do not exist yet (those are taken as written).
fn canonical_lenient(path: &Path) -> PathBuf {
    let mut rest = Vec::new();
    let mut p = path;
    loop {
        if let Ok(c) = std::fs::canonicalize(p) {
            let mut out = c;
            for part in rest.iter().rev() {
                match part {
                    std::path::Component::ParentDir => {
                        out.pop();
                    }
                    std::path::Component::Normal(n) => out.push(n),
                    _ => {}
                }
            }
            return out;
        }
        match (p.parent(), p.components().next_back()) {
            (Some(parent), Some(last)) => {
                rest.push(last);
                p = parent;
            }
            _ => return path.to_path_buf(),
        }
    }
}

/// Refuses an output folder the build must not write into: an empty path
/// (it would be the recipe's own folder), the file system root, the home
/// folder, and with `mode = "folder"` the scan folder, a folder inside it
/// or one that holds it, and a folder holding the reference (the build
/// writes its own `reference.off` there). The synth and sfm modes generate
/// their input inside the output on purpose. Whether the folder is one the
/// build made is checked when a build starts ([`crate::corpus::own::claim`]).
pub(super) fn check_output(
    recipe: &Path,
    written: &Path,
    output: &Path,
    folder: Option<&PathBuf>,
    reference: [(&str, &PathBuf); 2],
) -> Result<()> {
    let refuse = |key: &str, found: String, why: &str| {
        Err(Error::format(
            recipe,
            Location::Key(key.into()),
            "an output folder of its own for the corpus (a new or empty folder, or one an earlier build made)",
            found,
            why,
        ))
    };
    if written.as_os_str().is_empty() {
        return refuse(
            "corpus.output",
            "an empty path".into(),
            "an empty output would be the recipe's own folder; name a new folder, such as output = \"corpus\"",
        );
    }
    let out = canonical_lenient(output);
    let shown = format!("`{}` ({})", written.display(), out.display());
    if out.parent().is_none() {
        return refuse(
            "corpus.output",
            format!("{shown}, the file system root"),
            "name a new folder for the corpus",
        );
    }
    let home = std::env::var_os("HOME")
        .or_else(|| std::env::var_os("USERPROFILE"))
        .filter(|h| !h.is_empty())
        .map(|h| canonical_lenient(Path::new(&h)));
    if home.as_deref() == Some(out.as_path()) {
        return refuse(
            "corpus.output",
            format!("{shown}, your home folder"),
            "name a new folder for the corpus, such as ~/corpora/NAME",
        );
    }
    let Some(folder) = folder else {
        return Ok(());
    };
    let scans = canonical_lenient(folder);
    let clash = if out == scans {
        Some("the scan folder (input.folder)")
    } else if out.starts_with(&scans) {
        Some("inside the scan folder (input.folder), where its files would be read back as scans")
    } else if scans.starts_with(&out) {
        Some("a folder that holds the scan folder (input.folder)")
    } else {
        None
    };
    if let Some(clash) = clash {
        return refuse(
            "corpus.output",
            format!("{shown}: {clash} {}", scans.display()),
            "the build never writes into its inputs: choose an output folder outside input.folder, and input.folder outside the output",
        );
    }
    for (key, p) in reference {
        if canonical_lenient(p).starts_with(&out) {
            return refuse(
                key,
                format!("`{}`, inside the output folder {}", p.display(), out.display()),
                "the build writes the corpus (and its own reference.off) there: keep the reference outside the output folder",
            );
        }
    }
    Ok(())
}

/// Why `cache` cannot hold the stage cache, if it cannot: the output
/// folder or one holding it, the file system root, the home folder, or
/// (with `scans`, the scan folder) the scan folder, a folder inside it or
/// one holding it. Whether the folder is one
/// the build made is checked when a build starts
/// ([`crate::corpus::own::claim_cache`]).
pub fn check_cache(cache: &Path, output: &Path, scans: Option<&Path>) -> crate::Result<()> {
    let c = canonical_lenient(cache);
    let out = canonical_lenient(output);
    if out.starts_with(&c) {
        return Err(Error::setting(
            "cache",
            format!(
                "{} is or holds the output folder {}: the cache's stage folders would mix with \
             the corpus; name a folder of its own (the default is <output>/.cache)",
                c.display(),
                out.display()
            ),
        ));
    }
    if c.parent().is_none() {
        return Err(Error::setting(
            "cache",
            "the file system root cannot be a cache: name a new folder",
        ));
    }
    let home = std::env::var_os("HOME")
        .filter(|h| !h.is_empty())
        .map(|h| canonical_lenient(Path::new(&h)));
    if home.as_deref() == Some(c.as_path()) {
        return Err(Error::setting(
            "cache",
            "your home folder cannot be a cache: name a new folder, such as ~/facecorpus-cache",
        ));
    }
    if let Some(scans) = scans {
        let s = canonical_lenient(scans);
        if c.starts_with(&s) || s.starts_with(&c) {
            return Err(Error::setting(
                "cache",
                format!(
                "{} is, holds or lies inside the scan folder {}: the build never writes into its \
                 inputs; choose a cache folder outside input.folder",
                c.display(),
                s.display()
            ),
            ));
        }
    }
    Ok(())
}
