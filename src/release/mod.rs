//! Releases: freezing a built corpus into a versioned, hashed, described
//! folder, and checking such a folder later.
//!
//! [`release`] (`build-corpus release RECIPE [--version X.Y.Z]`) makes
//! `<releases>/X.Y.Z/` (layout in `schemas/release.md`):
//!
//! ```text
//! manifest.json          every other file with blake3 and size; version, previous
//!                        version, tool version, corpus manifest hash (written last)
//! README.md              the data card (Hugging Face front matter + sections)
//! croissant.json         Croissant 1.0 JSON-LD metadata of the Parquet tables
//! CHANGELOG.md           changes against the previous release
//! changelog.json         the same for programs
//! recipe.toml            the recipe the corpus was built from
//! release.toml           the release metadata used, when there was one
//! figures/*.png          average face, distance map, landmark errors, ICP, timings
//! data/<table>/<split>.parquet   faces, shapes, landmarks, iterations per split
//! corpus/                the frozen corpus: its manifest.json and every file it
//!                        lists, plus timings.parquet and build.json
//! ```
//!
//! A published version is immutable: releasing a version that exists is
//! refused, and so is a version not above the latest release. The release
//! is assembled in a hidden folder beside its final place and renamed into
//! place at the end, so an interrupted release leaves nothing half-made
//! (a later release removes such leftovers). [`verify`](fn@verify)
//! (`build-corpus verify DIR`) recomputes every file's blake3 and size and
//! reports missing, extra and changed files.
//!
//! The parts: [`meta`] (the optional metadata file beside the recipe),
//! [`read`] (reading a corpus back, with [`manifest`] in [`crate::published`]), [`stats`](crate::stats), [`canvas`] and [`plot`]
//! (drawing), [`figures`], [`changelog`] and [`card`] (data card and
//! Croissant).

pub mod baselines;
pub mod canvas;
pub mod card;
pub mod changelog;
pub mod figures;
pub mod meta;
pub mod model_figures;
pub mod plot;
pub mod render;
pub mod verify;

/// The release manifests and the corpus reader live a floor down, in
/// [`crate::published`], so that the scorer reads releases without
/// importing the release maker; they keep their paths here.
pub use crate::published::{manifest, read};

use crate::corpus::{FileEntry, Manifest};
use crate::error::{Error, Result};
use crate::io::parquet::ParquetStream;
use crate::recipe::{is_semver, Plan};
use arrow::array::{Array, BooleanArray, StringArray};
use changelog::Changelog;
use manifest::hash_file;
pub use manifest::{
    read_release_manifest, read_sealed, sealed_dir, ReleaseManifest, SealedManifest,
    MANIFEST_HASH_FILE, SEALED_SUFFIX,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
pub use verify::{verify, Mismatch, VerifyReport};

/// The tables that are also written per split under `data/`.
pub const SPLIT_TABLES: [&str; 4] = ["faces", "shapes", "landmarks", "iterations"];

/// The baselines' scores in a release ([`baselines`]), as JSON.
pub const BASELINES_FILE: &str = "benchmark/baselines.json";

/// How a release is made.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReleaseOptions {
    /// The version to publish (default: the recipe's `corpus.version`).
    pub version: Option<String>,
    /// Publish the test split's scans but not its registered shapes and
    /// landmarks; those go to the sealed folder beside the release.
    pub withhold_test: bool,
    /// Leave out the baselines ([`baselines`]), which register the test
    /// scans again with the other presets.
    pub no_baselines: bool,
}

/// What [`release`] made.
#[derive(Debug, Clone)]
pub struct ReleaseSummary {
    /// The version released.
    pub version: String,
    /// The version it follows.
    pub previous: Option<String>,
    /// The release folder.
    pub dir: PathBuf,
    /// Files the manifest lists (every file but the manifest).
    pub files: usize,
    /// Their total size in bytes.
    pub bytes: u64,
    /// The figures drawn (paths relative to the release folder).
    pub figures: Vec<String>,
    /// The changes against the previous release.
    pub changelog: Changelog,
    /// Things the release's author should fix (no licence stated, ...).
    pub warnings: Vec<String>,
    /// blake3 of the release's `manifest.json` (its identity, to cite).
    pub manifest_blake3: String,
    /// With `--withhold-test`: the sealed folder and its manifest's blake3.
    pub sealed: Option<(PathBuf, String)>,
}

/// The files every release has (besides its manifest and the sidecar).
pub(crate) const RELEASE_FILES: [&str; 6] = [
    "README.md",
    "croissant.json",
    "CHANGELOG.md",
    "changelog.json",
    "recipe.toml",
    "corpus/manifest.json",
];

/// A parsed `X.Y.Z`.
type Version = (u64, u64, u64);

pub(crate) fn parse_version(v: &str) -> Option<Version> {
    if !is_semver(v) {
        return None;
    }
    let mut it = v.split('.').map(|p| p.parse::<u64>().ok());
    Some((it.next()??, it.next()??, it.next()??))
}

/// The versions released in `releases` (folders named `X.Y.Z`), ascending.
pub fn existing_releases(releases: &Path) -> Result<Vec<String>> {
    let mut v: Vec<(Version, String)> = Vec::new();
    let rd = match std::fs::read_dir(releases) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(releases, e)),
    };
    for e in rd {
        let e = e.map_err(|e| Error::io(releases, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let (Some(ver), true) = (parse_version(&name), e.path().is_dir()) {
            v.push((ver, name));
        }
    }
    v.sort();
    Ok(v.into_iter().map(|(_, n)| n).collect())
}

/// Copies `src` to `dst` (creating folders), returning the copy's blake3 and size.
fn copy_hashed(src: &Path, dst: &Path) -> Result<(String, u64)> {
    if let Some(d) = dst.parent() {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let mut f = std::fs::File::open(src).map_err(|e| Error::io(src, e))?;
    let mut out = std::fs::File::create(dst).map_err(|e| Error::io(dst, e))?;
    let mut h = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).map_err(|e| Error::io(src, e))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        out.write_all(&buf[..k]).map_err(|e| Error::io(dst, e))?;
        n += k as u64;
    }
    out.sync_all().map_err(|e| Error::io(dst, e))?;
    Ok((h.finalize().to_hex().to_string(), n))
}

/// Every file under `root`, as sorted `/`-separated relative paths.
fn list_files(root: &Path) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for e in walkdir::WalkDir::new(root).sort_by_file_name() {
        let e = e.map_err(|e| {
            let p = e
                .path()
                .map(Path::to_path_buf)
                .unwrap_or_else(|| root.to_path_buf());
            Error::input(
                p.display().to_string(),
                format!("cannot list this folder: {e}"),
            )
        })?;
        if e.file_type().is_file() {
            if let Ok(rel) = e.path().strip_prefix(root) {
                out.push(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The resolved parameters of every stage (see [`crate::corpus::manifest::parameters`]), as
/// recorded in the corpus and release manifests and compared by the changelog.
pub fn parameters(plan: &Plan) -> Result<serde_json::Value> {
    crate::corpus::manifest::parameters(plan)
}

/// Whether process `pid` is alive (Linux: `/proc/<pid>`; elsewhere assumed alive).
fn alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Removes the half-made release folders of releases that were interrupted.
fn remove_leftovers(releases: &Path) {
    let Ok(rd) = std::fs::read_dir(releases) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some((_, pid)) = name
            .strip_prefix('.')
            .and_then(|n| n.split_once(".partial-"))
        {
            if pid
                .parse::<u32>()
                .is_ok_and(|p| p != std::process::id() && !alive(p))
            {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

/// Writes the per-split copies of the tables in `corpus_dir` into
/// `<out>/data/<table>/<split>.parquet`, one row group per source row
/// group. Returns, per table, the splits written and their row counts.
fn write_splits(
    corpus_dir: &Path,
    out: &Path,
    faces: &[read::FaceRow],
) -> Result<Vec<card::SplitFile>> {
    let mut by_split: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for f in faces {
        by_split
            .entry(f.split.as_str())
            .or_default()
            .insert(f.face.as_str());
    }
    let mut files = Vec::new();
    for table in SPLIT_TABLES {
        let src = corpus_dir.join(format!("{table}.parquet"));
        if !src.is_file() {
            continue;
        }
        let open = || -> Result<ParquetRecordBatchReaderBuilder<std::fs::File>> {
            let f = std::fs::File::open(&src).map_err(|e| Error::io(&src, e))?;
            ParquetRecordBatchReaderBuilder::try_new(f)
                .map_err(|e| Error::input(src.display().to_string(), e.to_string()))
        };
        let pq = |e: &dyn std::fmt::Display| Error::input(src.display().to_string(), e.to_string());
        let first = open()?;
        let schema = first.schema().clone();
        let groups = first.metadata().num_row_groups();
        drop(first);
        let mut streams: BTreeMap<&str, (ParquetStream, usize)> = BTreeMap::new();
        for g in 0..groups {
            let reader = open()?
                .with_row_groups(vec![g])
                .with_batch_size(1 << 20)
                .build()
                .map_err(|e| pq(&e))?;
            let mut batches = Vec::new();
            for b in reader {
                batches.push(b.map_err(|e| pq(&e))?);
            }
            let batch = arrow::compute::concat_batches(&schema, &batches).map_err(|e| pq(&e))?;
            let col = batch.column_by_name("face").ok_or_else(|| {
                Error::input(
                    src.display().to_string(),
                    "no column `face`; rebuild the corpus",
                )
            })?;
            let col =
                arrow::compute::cast(col, &arrow::datatypes::DataType::Utf8).map_err(|e| pq(&e))?;
            let ids = col.as_any().downcast_ref::<StringArray>().ok_or_else(|| {
                Error::input(src.display().to_string(), "column `face` is not text")
            })?;
            for (split, set) in &by_split {
                let mask: BooleanArray = (0..ids.len())
                    .map(|i| Some(!ids.is_null(i) && set.contains(ids.value(i))))
                    .collect();
                let part =
                    arrow::compute::filter_record_batch(&batch, &mask).map_err(|e| pq(&e))?;
                if part.num_rows() == 0 {
                    continue;
                }
                let rel = format!("data/{table}/{split}.parquet");
                let entry = streams
                    .entry(split)
                    .or_insert_with(|| (ParquetStream::new(&out.join(&rel)), 0));
                entry.1 += part.num_rows();
                entry.0.write(part)?;
            }
        }
        for (split, (stream, rows)) in streams {
            if stream.finish()? {
                files.push(card::SplitFile {
                    table: table.to_string(),
                    split: split.to_string(),
                    path: format!("data/{table}/{split}.parquet"),
                    rows,
                });
            }
        }
    }
    Ok(files)
}

/// Copies every file of the corpus at `src` that its manifest lists, plus
/// the manifest, `timings.parquet` and `build.json`, into `dst`, checking
/// each copy against the hash recorded for it.
fn freeze_corpus(src: &Path, dst: &Path, recipe: &Path) -> Result<()> {
    let (m, _) = read::manifest(src)?;
    let rebuild = format!(
        "rebuild the corpus (build-corpus {}) before releasing",
        recipe.display()
    );
    for f in &m.files {
        let from = src.join(&f.path);
        if !from.is_file() {
            return Err(Error::input(
                from.display().to_string(),
                format!("listed in the corpus manifest but missing; {rebuild}"),
            ));
        }
        let (h, n) = copy_hashed(&from, &dst.join(&f.path))?;
        if h != f.blake3 || n != f.size {
            return Err(Error::input(
                from.display().to_string(),
                format!(
                    "changed since the corpus was built (the manifest says {} bytes, blake3 {}; found {n} bytes, blake3 {h}); {rebuild}",
                    f.size, f.blake3
                ),
            ));
        }
    }
    copy_hashed(&src.join("manifest.json"), &dst.join("manifest.json"))?;
    let build = src.join("build.json");
    if build.is_file() {
        copy_hashed(&build, &dst.join("build.json"))?;
        let text = std::fs::read_to_string(&build).map_err(|e| Error::io(&build, e))?;
        let bj: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            Error::input(
                build.display().to_string(),
                format!("not JSON ({e}); {rebuild}"),
            )
        })?;
        if let Some(t) = bj.get("timings") {
            let t: FileEntry = serde_json::from_value(t.clone()).map_err(|e| {
                Error::input(
                    build.display().to_string(),
                    format!("bad `timings` entry ({e}); {rebuild}"),
                )
            })?;
            let from = src.join(&t.path);
            let (h, n) = copy_hashed(&from, &dst.join(&t.path))?;
            if h != t.blake3 || n != t.size {
                return Err(Error::input(
                    from.display().to_string(),
                    format!("changed since the corpus was built (build.json records another hash); {rebuild}"),
                ));
            }
        }
    }
    Ok(())
}

/// Freezes the corpus of `plan` into `<plan.releases>/<version>/`, where
/// the version is `version` or else the recipe's `corpus.version`.
///
/// Refused (with a message that says what to do) when the version is not
/// `X.Y.Z`, when it is already released or not above the latest release,
/// when there is no built corpus, when the corpus was built from another
/// recipe, or when a corpus file changed since the build.
pub fn release(plan: &Plan, version: Option<&str>) -> Result<ReleaseSummary> {
    release_with(
        plan,
        &ReleaseOptions {
            version: version.map(str::to_string),
            ..Default::default()
        },
    )
}

/// [`release`] with every option; with [`ReleaseOptions::withhold_test`]
/// the test split's answers go to `<releases>/X.Y.Z.sealed/`.
pub fn release_with(plan: &Plan, opts: &ReleaseOptions) -> Result<ReleaseSummary> {
    let recipe = &plan.recipe_path;
    let version = opts.version.as_deref().unwrap_or(&plan.version).to_string();
    let ver = release_version(&version, recipe)?;
    let out = &plan.output;
    if !out.join("manifest.json").is_file() {
        return Err(Error::input(
            out.display().to_string(),
            format!(
                "no corpus here (no manifest.json); build it first: build-corpus {}",
                recipe.display()
            ),
        ));
    }
    // One writer at a time in the corpus folder (a build publishing while
    // it is frozen would mix two corpora) and in the releases folder.
    let corpus_lock = crate::corpus::own::Lock::acquire(out, "release")?;
    let mut notes: Vec<String> = corpus_lock.note.iter().cloned().collect();
    if crate::corpus::publish::recover(out)? {
        notes.push(format!("an earlier build was interrupted while publishing into {}; its previous corpus was put back", out.display()));
    }
    let (manifest, _) = read::manifest(out)?;
    check_built(plan, out, &manifest)?;
    let releases = &plan.releases;
    let final_dir = releases.join(&version);
    let previous = previous_release(plan, &version, ver, &final_dir)?;
    let sealed_final = sealed_dir(&final_dir);

    std::fs::create_dir_all(releases).map_err(|e| Error::io(releases, e))?;
    let same = std::fs::canonicalize(releases).ok() == std::fs::canonicalize(out).ok();
    let _releases_lock = if same {
        None
    } else {
        let l = crate::corpus::own::Lock::acquire(releases, "release")?;
        notes.extend(l.note.clone());
        Some(l)
    };
    remove_leftovers(releases);
    let tmp = releases.join(format!(".{version}.partial-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let sealed_tmp = opts.withhold_test.then(|| {
        releases.join(format!(
            ".{version}{SEALED_SUFFIX}.partial-{}",
            std::process::id()
        ))
    });
    let clean = || {
        let _ = std::fs::remove_dir_all(&tmp);
        if let Some(t) = &sealed_tmp {
            let _ = std::fs::remove_dir_all(t);
        }
    };
    let work = releases.join(format!(
        ".{version}.baselines.partial-{}",
        std::process::id()
    ));
    let baseline_work = (!opts.no_baselines).then_some(work.as_path());
    let made = assemble(
        plan,
        &version,
        previous.as_deref(),
        &tmp,
        sealed_tmp.as_deref(),
        baseline_work,
    );
    let _ = std::fs::remove_dir_all(&work);
    let mut summary = match made {
        Ok(s) => s,
        Err(e) => {
            clean();
            return Err(e);
        }
    };
    // The sealed part first: a release never stands without it.
    if let Some(t) = &sealed_tmp {
        if let Err(e) = std::fs::rename(t, &sealed_final) {
            clean();
            return Err(Error::output(
                sealed_final.display().to_string(),
                format!("could not move the sealed part into place ({e})"),
            ));
        }
    }
    if let Err(e) = std::fs::rename(&tmp, &final_dir) {
        clean();
        if sealed_tmp.is_some() {
            let _ = std::fs::remove_dir_all(&sealed_final);
        }
        return Err(Error::output(
            final_dir.display().to_string(),
            format!("could not move the finished release into place ({e}); if another release of {version} was made meanwhile, it stands"),
        ));
    }
    if let Some((p, _)) = &mut summary.sealed {
        *p = sealed_final;
    }
    summary.dir = final_dir;
    summary.warnings.splice(0..0, notes);
    Ok(summary)
}

/// The release version `version` as numbers, or the error saying why it
/// is not one (`recipe` names where to set it).
fn release_version(version: &str, recipe: &Path) -> Result<Version> {
    let Some(ver) = parse_version(version) else {
        let tagged = if version.contains(['-', '+']) {
            " (pre-release and build tags such as -rc.1 are not supported: a release is final; publish the candidate as its own X.Y.Z)"
        } else {
            ""
        };
        return Err(Error::setting(
            "release",
            format!("`{version}` is not a version X.Y.Z (three whole numbers without leading zeros, such as 1.2.3){tagged}; give --version X.Y.Z or set corpus.version in {}", recipe.display()),
        ));
    };
    Ok(ver)
}

/// Refuses to release the corpus in `out` (its `manifest`) unless it was
/// built from this recipe and these stage parameters and has a registered
/// face.
fn check_built(plan: &Plan, out: &Path, manifest: &Manifest) -> Result<()> {
    let recipe = &plan.recipe_path;
    if manifest.recipe_blake3 != plan.recipe_hash {
        return Err(Error::input(
            out.display().to_string(),
            format!(
                "the corpus was built from another version of the recipe (blake3 {} in its manifest, {} now); build it again with build-corpus {} before releasing",
                manifest.recipe_blake3,
                plan.recipe_hash,
                recipe.display()
            ),
        ));
    }
    if manifest.parameters != crate::corpus::manifest::parameters(plan)? {
        return Err(Error::input(
            out.display().to_string(),
            format!(
                "the corpus was built with other stage parameters or stage versions than this tool and recipe resolve to now (a newer facecorpus?); build it again with build-corpus {} before releasing",
                recipe.display()
            ),
        ));
    }
    if manifest.faces_ok == 0 {
        return Err(Error::input(
            out.display().to_string(),
            "the corpus has no registered faces; there is nothing to release (see the rejected scans in faces.parquet)",
        ));
    }
    Ok(())
}

/// Refuses a `version` (numbers `ver`, folder `final_dir`) already
/// released, sealed without its release, or not above the latest release;
/// returns the release before it, if any.
fn previous_release(
    plan: &Plan,
    version: &str,
    ver: Version,
    final_dir: &Path,
) -> Result<Option<String>> {
    let (recipe, releases) = (&plan.recipe_path, &plan.releases);
    if final_dir.exists() {
        return Err(Error::output(
            final_dir.display().to_string(),
            format!("release {version} already exists and a published version is immutable; release a new version instead (--version X.Y.Z, or corpus.version in {})", recipe.display()),
        ));
    }
    let sealed_final = sealed_dir(final_dir);
    if sealed_final.exists() {
        return Err(Error::output(
            sealed_final.display().to_string(),
            format!("a sealed folder of {version} exists without its release (left by an interrupted release, or put there by hand); move it away, then release again"),
        ));
    }
    let existing = existing_releases(releases)?;
    if let Some(latest) = existing.last() {
        if parse_version(latest).is_some_and(|l| l >= ver) {
            return Err(Error::setting(
                releases.display().to_string(),
                format!("version {version} is not above the latest release {latest}; release a higher version (--version X.Y.Z, or corpus.version in {})", recipe.display()),
            ));
        }
    }
    Ok(existing
        .iter()
        .rev()
        .find(|v| parse_version(v).is_some_and(|p| p < ver))
        .cloned())
}

/// Builds the whole release in `dir` (the hidden temporary folder), and,
/// with `sealed`, its sealed part there.
fn assemble(
    plan: &Plan,
    version: &str,
    previous: Option<&str>,
    dir: &Path,
    sealed: Option<&Path>,
    baseline_work: Option<&Path>,
) -> Result<ReleaseSummary> {
    let recipe = &plan.recipe_path;
    let cdir = dir.join("corpus");
    freeze_corpus(&plan.output, &cdir, recipe)?;
    copy_hashed(recipe, &dir.join("recipe.toml"))?;
    let (meta, meta_path) = meta::load(recipe)?;
    if let Some(p) = &meta_path {
        copy_hashed(p, &dir.join("release.toml"))?;
    }
    let corpus = read::Corpus::read(&cdir)?;
    let params = parameters(plan)?;

    let mut splits = write_splits(&cdir, dir, &corpus.faces)?;
    std::fs::create_dir_all(dir.join("figures")).map_err(|e| Error::io(dir, e))?;
    let figures = figures::write_all(&corpus, dir)?;
    let model = read::model(&cdir)?;
    let baselines = match baseline_work {
        Some(w) => {
            let b = baselines::run(plan, &cdir, w)?;
            let text = serde_json::to_string_pretty(&b)
                .map_err(|e| Error::output("baselines", e.to_string()))?;
            crate::io::write_atomic(&dir.join(BASELINES_FILE), format!("{text}\n").as_bytes())?;
            Some(b)
        }
        None => None,
    };
    let withheld = match sealed {
        Some(sdir) => Some(withhold_test(
            plan,
            version,
            &corpus,
            dir,
            sdir,
            &mut splits,
        )?),
        None => None,
    };

    let (log, previous_manifest_blake3) =
        write_changelog(plan, version, previous, &corpus, &params, dir)?;

    let input = card::CardInput {
        plan,
        meta: &meta,
        meta_path: meta_path.as_deref(),
        corpus: &corpus,
        version,
        previous,
        parameters: &params,
        changelog: &log,
        figures: &figures,
        splits: &splits,
        release_dir: dir,
        withheld: withheld.as_ref(),
        baselines: baselines.as_ref(),
        model: model.as_ref(),
    };
    let warnings = write_card(&meta, &input, dir)?;

    // The manifest, last.
    let files = hashed_files(dir)?;
    let m = ReleaseManifest {
        tool: "facecorpus".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        corpus_tool_version: corpus.manifest.tool_version.clone(),
        name: plan.name.clone(),
        version: version.to_string(),
        previous_version: previous.map(str::to_string),
        previous_manifest_blake3,
        recipe_blake3: plan.recipe_hash.clone(),
        corpus_manifest_blake3: corpus.manifest_blake3.clone(),
        faces_ok: corpus.manifest.faces_ok,
        faces_rejected: corpus.manifest.faces_rejected,
        reference_vertices: corpus.manifest.reference_vertices,
        parameters: params,
        files,
        withheld: withheld
            .as_ref()
            .map(|w| w.files.clone())
            .unwrap_or_default(),
        sealed_manifest_blake3: withheld.as_ref().map(|w| w.manifest_blake3.clone()),
    };
    let text =
        serde_json::to_string_pretty(&m).map_err(|e| Error::output("manifest", e.to_string()))?;
    let manifest_text = format!("{text}\n");
    crate::io::write_atomic(&dir.join("manifest.json"), manifest_text.as_bytes())?;
    let manifest_blake3 = blake3::hash(manifest_text.as_bytes()).to_hex().to_string();
    crate::io::write_atomic(
        &dir.join(MANIFEST_HASH_FILE),
        format!("{manifest_blake3}\n").as_bytes(),
    )?;
    let bytes = m.files.iter().map(|f| f.size).sum::<u64>() + text.len() as u64 + 1;
    Ok(ReleaseSummary {
        version: version.to_string(),
        previous: previous.map(str::to_string),
        dir: dir.to_path_buf(),
        files: m.files.len(),
        bytes,
        figures: figures.iter().map(|f| f.spec.file.to_string()).collect(),
        changelog: log,
        warnings,
        manifest_blake3,
        sealed: withheld.map(|w| (sealed.unwrap_or(dir).to_path_buf(), w.manifest_blake3)),
    })
}

/// Writes the changelog against the `previous` release (`CHANGELOG.md`,
/// `changelog.json`); returns it and the previous release's manifest hash.
fn write_changelog(
    plan: &Plan,
    version: &str,
    previous: Option<&str>,
    corpus: &read::Corpus,
    params: &serde_json::Value,
    dir: &Path,
) -> Result<(Changelog, Option<String>)> {
    let prev_loaded = match previous {
        Some(v) => {
            let pdir = plan.releases.join(v);
            let pm = read_release_manifest(&pdir)?;
            let pc = read::Corpus::read(&pdir.join("corpus"))?;
            let (ph, _) = hash_file(&pdir.join("manifest.json"))?;
            Some((v.to_string(), pm, pc, ph))
        }
        None => None,
    };
    let prev = prev_loaded
        .as_ref()
        .map(|(v, pm, pc, _)| changelog::Previous {
            version: v,
            corpus: pc,
            parameters: &pm.parameters,
        });
    let log = changelog::compare(version, corpus, params, prev.as_ref())?;
    crate::io::write_atomic(
        &dir.join("CHANGELOG.md"),
        log.markdown(&plan.name).as_bytes(),
    )?;
    let lj = serde_json::to_string_pretty(&log)
        .map_err(|e| Error::output("changelog", e.to_string()))?;
    crate::io::write_atomic(&dir.join("changelog.json"), format!("{lj}\n").as_bytes())?;
    Ok((log, prev_loaded.map(|p| p.3)))
}

/// Writes the data card (`README.md`, from the metadata's template or the
/// built-in one) and its Croissant twin; returns the card's warnings.
fn write_card(
    meta: &meta::ReleaseMeta,
    input: &card::CardInput,
    dir: &Path,
) -> Result<Vec<String>> {
    let template = match &meta.template {
        Some(t) => std::fs::read_to_string(t).map_err(|e| Error::io(t, e))?,
        None => card::TEMPLATE.to_string(),
    };
    let template_name = meta.template.as_ref().map_or_else(
        || "data-cards/template.md".to_string(),
        |t| t.display().to_string(),
    );
    let (text, warnings) = card::render(&template, &template_name, input)?;
    crate::io::write_atomic(&dir.join("README.md"), text.as_bytes())?;
    let cr = card::croissant(input)?;
    crate::io::write_atomic(&dir.join("croissant.json"), format!("{cr}\n").as_bytes())?;
    Ok(warnings)
}

/// Every file of the release in `dir` with its blake3 and size, but the
/// manifest and its hash.
fn hashed_files(dir: &Path) -> Result<Vec<FileEntry>> {
    let mut files = Vec::new();
    for rel in list_files(dir)? {
        if rel == "manifest.json" || rel == MANIFEST_HASH_FILE {
            continue;
        }
        let (blake3, size) = hash_file(&dir.join(&rel))?;
        files.push(FileEntry {
            path: rel,
            blake3,
            size,
        });
    }
    Ok(files)
}

/// What `--withhold-test` ([`ReleaseOptions::withhold_test`]) set aside.
#[derive(Debug, Clone, PartialEq)]
pub struct Withheld {
    /// The withheld files (paths as in an unsealed release), sorted.
    pub files: Vec<String>,
    /// The test scans published instead (paths in the release), sorted.
    pub scans: Vec<String>,
    /// Registered test faces.
    pub faces: usize,
    /// blake3 of the sealed folder's `manifest.json`.
    pub manifest_blake3: String,
}

/// Moves the test split's answers (the corpus's `shapes.parquet` and
/// `landmarks.parquet`, which hold every face, the test faces' meshes and
/// the test split files of those tables) from the release being made in
/// `dir` to `sealed`, writes the sealed manifest, and copies the
/// registered test faces' scans into `dir/scans/` (checked against the
/// hashes the corpus recorded). `splits` loses the withheld files.
fn withhold_test(
    plan: &Plan,
    version: &str,
    corpus: &read::Corpus,
    dir: &Path,
    sealed: &Path,
    splits: &mut Vec<card::SplitFile>,
) -> Result<Withheld> {
    let test: Vec<&read::FaceRow> = corpus
        .faces
        .iter()
        .filter(|f| f.ok() && f.split == "test")
        .collect();
    if test.is_empty() {
        return Err(Error::setting(
            "release --withhold-test",
            "the corpus has no registered test face, so there is nothing to withhold; release without --withhold-test, or raise split.test_fraction",
        ));
    }
    let mut files: Vec<String> = vec![
        "corpus/shapes.parquet".into(),
        "corpus/landmarks.parquet".into(),
    ];
    files.extend(test.iter().map(|f| format!("corpus/meshes/{}.off", f.face)));
    files.extend([
        "data/shapes/test.parquet".into(),
        "data/landmarks/test.parquet".into(),
    ]);
    files.retain(|f| dir.join(f).is_file());
    files.sort();
    std::fs::create_dir_all(sealed).map_err(|e| Error::io(sealed, e))?;
    let mut entries = Vec::new();
    for rel in &files {
        let (from, to) = (dir.join(rel), sealed.join(rel));
        if let Some(d) = to.parent() {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        std::fs::rename(&from, &to).map_err(|e| Error::io(&from, e))?;
        let (blake3, size) = hash_file(&to)?;
        entries.push(FileEntry {
            path: rel.clone(),
            blake3,
            size,
        });
    }
    splits.retain(|s| !files.contains(&s.path));
    let m = SealedManifest {
        tool: "facecorpus".into(),
        name: plan.name.clone(),
        version: version.to_string(),
        corpus_manifest_blake3: corpus.manifest_blake3.clone(),
        files: entries,
    };
    let text = serde_json::to_string_pretty(&m)
        .map_err(|e| Error::output("sealed manifest", e.to_string()))?;
    let text = format!("{text}\n");
    crate::io::write_atomic(&sealed.join("manifest.json"), text.as_bytes())?;
    let manifest_blake3 = blake3::hash(text.as_bytes()).to_hex().to_string();

    let mut scans = Vec::new();
    for f in &test {
        let from = plan.folder.join(&f.source);
        let rel = format!("scans/{}", f.source);
        let (h, _) = copy_hashed(&from, &dir.join(&rel))?;
        if h != f.source_blake3 {
            return Err(Error::input(
                from.display().to_string(),
                format!(
                    "changed since the corpus was built (blake3 {h}, the corpus recorded {}); rebuild the corpus (build-corpus {}) before releasing",
                    f.source_blake3,
                    plan.recipe_path.display()
                ),
            ));
        }
        scans.push(rel);
    }
    scans.sort();
    Ok(Withheld {
        files,
        scans,
        faces: test.len(),
        manifest_blake3,
    })
}
