//! The data card (`README.md` of a release) and its Croissant JSON-LD
//! twin (`croissant.json`).
//!
//! The card is the template `data-cards/template.md` (built in; a release
//! metadata file may name another) with every `{{name}}` replaced by a
//! generated section. The names are listed in [`PLACEHOLDERS`] and in
//! `schemas/release.md`; an unknown name is an error naming the template
//! and its line. The front matter is YAML that the Hugging Face Hub reads:
//! licence, pretty name, size category, task categories, tags and one
//! `configs` entry per table pointing at its per-split Parquet files.

use super::changelog::Changelog;
use super::figures::{stage_names, Figure};
use super::meta::{self, ReleaseMeta};
use super::plot::fmt_sig;
use super::read::Corpus;
use crate::error::{Error, Location, Result};
use crate::landmarks::LandmarkName;
use crate::recipe::{InputMode, Plan};
use crate::stats::{share_within, summary};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The built-in template, `data-cards/template.md`.
pub const TEMPLATE: &str = include_str!("../../data-cards/template.md");

/// The names a template may use, each filled with a generated section.
pub const PLACEHOLDERS: [&str; 25] = [
    "front_matter",
    "pretty_name",
    "version",
    "previous",
    "tool_version",
    "license",
    "faces_line",
    "changes_line",
    "summary",
    "contents",
    "how_made",
    "sources",
    "subjects",
    "splits",
    "landmarks",
    "registration",
    "benchmark",
    "model",
    "timing",
    "figures",
    "rejected",
    "limitations",
    "loading",
    "integrity",
    "citation",
];

/// One per-split table file of the release.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitFile {
    /// Table name (`faces`, `shapes`, ...).
    pub table: String,
    /// Split name.
    pub split: String,
    /// Path relative to the release folder.
    pub path: String,
    /// Rows.
    pub rows: usize,
}

/// Everything the card is made from.
pub struct CardInput<'a> {
    /// The resolved recipe.
    pub plan: &'a Plan,
    /// The release metadata (default when there is no file).
    pub meta: &'a ReleaseMeta,
    /// The metadata file, if there was one.
    pub meta_path: Option<&'a Path>,
    /// The frozen corpus.
    pub corpus: &'a Corpus,
    /// This release's version.
    pub version: &'a str,
    /// The version it follows.
    pub previous: Option<&'a str>,
    /// Resolved parameters (as in the release manifest).
    pub parameters: &'a serde_json::Value,
    /// The changelog.
    pub changelog: &'a Changelog,
    /// The figures drawn.
    pub figures: &'a [Figure],
    /// The per-split tables.
    pub splits: &'a [SplitFile],
    /// With `--withhold-test`: what was withheld and published instead.
    pub withheld: Option<&'a super::Withheld>,
    /// The baselines' scores (none with `--no-baselines`).
    pub baselines: Option<&'a super::baselines::Baselines>,
    /// The corpus's shape model (`corpus/model/`), if it has one.
    pub model: Option<&'a (
        crate::corpus::shape::ModelInfo,
        Vec<crate::shape_model::quality::Row>,
    )>,
    /// The release folder being assembled.
    pub release_dir: &'a Path,
}

impl CardInput<'_> {
    fn synthetic(&self) -> bool {
        self.plan.mode == InputMode::Synth
    }

    fn pretty_name(&self) -> String {
        self.meta
            .pretty_name
            .clone()
            .unwrap_or_else(|| self.plan.name.clone())
    }

    fn license(&self) -> String {
        self.meta
            .license
            .clone()
            .unwrap_or_else(|| "unknown".into())
    }
}

/// A YAML double-quoted scalar (JSON string syntax is valid YAML).
fn yq(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

/// Text safe inside a Markdown table cell.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

fn mm(v: f64) -> String {
    fmt_sig(v)
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.0} %", v * 100.0)
    } else {
        "-".into()
    }
}

/// Hub size category for `n` examples.
pub fn size_category(n: usize) -> &'static str {
    match n {
        0..=999 => "n<1K",
        1_000..=9_999 => "1K<n<10K",
        10_000..=99_999 => "10K<n<100K",
        100_000..=999_999 => "100K<n<1M",
        _ => "1M<n<10M",
    }
}

fn split_order(a: &str) -> (u8, String) {
    let rank = match a {
        "train" => 0,
        "validation" => 1,
        "test" => 2,
        _ => 3,
    };
    (rank, a.to_string())
}

fn front_matter(i: &CardInput) -> String {
    let mut s = String::new();
    let license = i.license();
    let _ = writeln!(s, "license: {}", yq(&license));
    if let Some(d) = &i.meta.license_details {
        let _ = writeln!(s, "license_name: {}", yq(d));
    }
    let _ = writeln!(s, "pretty_name: {}", yq(&i.pretty_name()));
    let _ = writeln!(
        s,
        "size_categories:\n- {}",
        yq(size_category(i.corpus.faces.len()))
    );
    let tasks: Vec<String> = if i.meta.task_categories.is_empty() {
        vec!["other".into()]
    } else {
        i.meta.task_categories.clone()
    };
    s.push_str("task_categories:\n");
    for t in &tasks {
        let _ = writeln!(s, "- {}", yq(t));
    }
    let mut tags: Vec<String> = [
        "3d",
        "faces",
        "3d-faces",
        "mesh",
        "dense-correspondence",
        "biometrics",
    ]
    .iter()
    .map(|t| t.to_string())
    .collect();
    if i.synthetic() {
        tags.push("synthetic".into());
    }
    for t in &i.meta.tags {
        if !tags.contains(t) {
            tags.push(t.clone());
        }
    }
    s.push_str("tags:\n");
    for t in &tags {
        let _ = writeln!(s, "- {}", yq(t));
    }
    s.push_str("configs:\n");
    let mut by: BTreeMap<&str, Vec<&SplitFile>> = BTreeMap::new();
    for f in i.splits {
        by.entry(f.table.as_str()).or_default().push(f);
    }
    for table in super::SPLIT_TABLES {
        let Some(files) = by.get_mut(table) else {
            continue;
        };
        files.sort_by_key(|f| split_order(&f.split));
        let _ = writeln!(s, "- config_name: {table}");
        if table == "faces" {
            s.push_str("  default: true\n");
        }
        s.push_str("  data_files:\n");
        for f in files.iter() {
            let _ = writeln!(s, "  - split: {}\n    path: {}", f.split, yq(&f.path));
        }
    }
    s.trim_end().to_string()
}

fn summary_section(i: &CardInput) -> Result<String> {
    let c = i.corpus;
    let reference = c.mesh("reference.off")?;
    let n_ok = c.ok_faces().count();
    let n_rej = c.faces.len() - n_ok;
    let mut s = String::new();
    if let Some(p) = &i.meta.summary {
        let _ = writeln!(s, "{}\n", p.trim());
    }
    let _ = writeln!(
        s,
        "{} is a dense-correspondence corpus of 3D face meshes: {n_ok} face scans re-expressed in the topology of one reference face ({} vertices, {} triangles), so that vertex *i* is the same anatomical point on every face{}. It was built with facecorpus following Rostami (2018), chapters 3 to 5: each scan is cleaned, scaled and smoothed, the reference is warped onto it by a thin-plate spline through 16 facial landmarks and pulled onto its surface by a normal-ray ICP. It holds the registered faces (tables and OFF meshes), their landmarks, per-iteration registration statistics, the average face and per-face timings.",
        i.pretty_name(),
        reference.n_vertices(),
        reference.n_triangles(),
        if n_rej > 0 {
            format!(" ({n_rej} further scan(s) were rejected, see below)")
        } else {
            String::new()
        }
    );
    if i.synthetic() {
        let sy = &i.plan.synth;
        let _ = writeln!(
            s,
            "\n**The faces are synthetic.** Every scan was procedurally generated by the facecorpus synthetic face generator ({} faces, about {} vertices per scan, seed {}), with a virtual laser scanner's noise and eye spikes: there are no real subjects and no person's face is in this data. Because the generator knows the true correspondence, the corpus also carries dense ground truth and the registration's correspondence error against it. It is a demonstration and test corpus, not a sample of human faces.",
            sy.faces, sy.scan_vertices, sy.seed
        );
    }
    if i.plan.mode == InputMode::Sfm {
        let o = &i.plan.sfm;
        let _ = writeln!(
            s,
            "\n**The faces are drawn from the Surrey Face Model** (a PCA shape model of real faces; see its licence): {} random identities, {:.0} % of them with a random expression, each re-scanned by facecorpus's virtual laser scanner (about {} vertices, noise and eye spikes, seed {}). No scan is of a real person; the model's shape space was learnt from real people. The corpus carries dense ground truth (the model faces) and the correspondence error against it.",
            o.faces, o.expression_fraction * 100.0, o.scan_vertices, o.seed
        );
    }
    Ok(s.trim_end().to_string())
}

fn contents_section(i: &CardInput) -> String {
    let mut s = String::from("| path | what |\n|---|---|\n");
    let rows = [
        ("README.md", "this data card"),
        ("croissant.json", "Croissant 1.0 JSON-LD metadata of the tables"),
        ("CHANGELOG.md, changelog.json", "changes against the previous release"),
        ("manifest.json", "every file of the release with its blake3 and size"),
        ("recipe.toml", "the recipe the corpus was built from"),
        ("figures/", "the figures of this card (PNG)"),
        ("data/<table>/<split>.parquet", "the tables `faces`, `shapes`, `landmarks`, `iterations` split by `split`"),
        ("corpus/faces.parquet", "one row per scan: source, hashes, split, status, reason, counts, final distance and truth statistics"),
        ("corpus/shapes.parquet", "the registered vertices of every face: `face, vertex, x, y, z, distance_mm` (mm)"),
        ("corpus/landmarks.parquet", "each scan's 16 landmarks (`origin = file`) and where the reference's land (`registered`) with the distance"),
        ("corpus/iterations.parquet", "distance (and truth error) after every registration step"),
        ("corpus/timings.parquet", "wall time per face and stage (ms)"),
        ("corpus/reference.off", "the reference face; its vertex order is the corpus's"),
        ("corpus/average.off", "the mean of the registered faces after similarity alignment"),
        ("corpus/meshes/<face>.off", "every registered face in the reference topology"),
        ("corpus/manifest.json", "the corpus manifest: inputs (every scan with its blake3), outputs, recipe hash"),
    ];
    for (p, w) in rows {
        let _ = writeln!(s, "| `{p}` | {w} |");
    }
    if i.model.is_some() {
        s.push_str("| `corpus/model/` | the shape model of the train split: `shape-model.npz` (mean, components, variances; `numpy.load`), `quality.parquet`, `model.json` (see Shape model) |\n");
    }
    if i.meta_path.is_some() {
        s.push_str("| `release.toml` | the release metadata this card was made with |\n");
    }
    s.push_str("\nCoordinates are in millimetres in a right-handed frame: +z up, +y toward the viewer, +x to the subject's right. Column meanings are those of facecorpus's `schemas/tables.md`. The whole tables under `corpus/` are the frozen corpus (byte for byte what the build wrote, checked against its manifest); the files under `data/` are the same rows split by the `split` column, for the Hugging Face Hub and other split-aware loaders.");
    s
}

/// A JSON value as plain text: strings unquoted, objects as
/// `key value, key value`.
fn plain(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(t) => t.clone(),
        serde_json::Value::Object(m) => m
            .iter()
            .map(|(k, x)| format!("{k} {}", plain(x)))
            .collect::<Vec<_>>()
            .join(", "),
        other => other.to_string(),
    }
}

fn how_made_section(i: &CardInput) -> Result<String> {
    let p = i.plan;
    let c = i.corpus;
    let reference = c.mesh("reference.off")?;
    let ref_entry = c
        .manifest
        .inputs
        .iter()
        .find(|f| f.path.starts_with("reference:") && !f.path.ends_with(".json"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Built by facecorpus {} (corpus written by facecorpus {}) from the recipe `recipe.toml` of this folder (blake3 `{}`), with the registration preset `{}`. The stages, in order, and their parameters:\n",
        env!("CARGO_PKG_VERSION"),
        c.manifest.tool_version,
        p.recipe_hash,
        p.preset
    );
    let reg = &p.register;
    let j = |v: serde_json::Result<serde_json::Value>| v.map(|x| plain(&x)).unwrap_or_default();
    let input_line = if i.synthetic() {
        format!(
            "the built-in synthetic generator wrote {} scans of about {} vertices and a {}-vertex reference (seed {}); scans `{}`",
            p.synth.faces, p.synth.scan_vertices, p.synth.reference_vertices, p.synth.seed, p.glob
        )
    } else if p.mode == InputMode::Sfm {
        format!(
            "{} Surrey Face Model faces re-scanned by the virtual scanner (about {} vertices, seed {}), the model's mean face as the reference; scans `{}`",
            p.sfm.faces, p.sfm.scan_vertices, p.sfm.seed, p.glob
        )
    } else {
        format!(
            "scans matching `{}` in the input folder, format {}, {} mm per input unit, rotated into the canonical frame{}",
            p.glob,
            p.format.map_or_else(|| "from each file's extension".to_string(), |f| j(serde_json::to_value(f))),
            p.frame.mm_per_unit,
            if p.frame_auto {
                " (each scan's axes found by fitting an average face, `input.up = \"auto\"`; `faces.parquet` column `frame`)"
            } else {
                ""
            }
        )
    };
    let stages = [
        ("ingest", input_line),
        (
            "clean",
            format!(
                "merge duplicate vertices, drop degenerate, duplicate and unreferenced elements; keep components: {} (thesis 3.2.1)",
                j(serde_json::to_value(p.clean.components))
            ),
        ),
        ("normalise", "scale each face to unit height and keep the factor (mm per unit, thesis 3.2.2)".into()),
        ("despike", format!("spike removal along the front axis, before smoothing (thesis 5.2.1 smooths first): {}", j(serde_json::to_value(p.despike)))),
        (
            "smooth",
            format!(
                "Taubin smoothing, {} iterations, lambda {}, mu {} (thesis 3.2.2)",
                p.smooth.iterations, p.smooth.lambda, p.smooth.mu
            ),
        ),
        (
            "landmarks",
            if p.detects() {
                format!(
                    "detected: the expert rules for 10 landmarks (thesis 3.2.3) on the per-vertex features (curvature, shape index, heat-kernel signatures, colour), then {} (thesis 4.2); checked for side, order and shape; the registration uses {}",
                    if p.trained { "the trained classifiers for the eye corners and nostrils" } else { "no trained classifier (landmarks.trained = false)" },
                    p.registration_landmarks.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", ")
                )
            } else {
                format!("read from each scan's landmark file `{}`", p.landmarks)
            },
        ),
        ("tps", format!("thin-plate spline through the shared landmarks: {}", j(serde_json::to_value(&reg.tps)))),
        ("refit", format!("coarse-to-fine TPS refit on closest-point matches: {}", j(serde_json::to_value(&reg.refit)))),
        ("icp", format!("normal-ray ICP (thesis 5.2): {}", j(serde_json::to_value(&reg.icp)))),
        (
            "measure",
            "distance from each registered vertex to the scan surface, over the vertices that lie over the scan (closest point not on a border triangle); correspondence error against dense truth where it exists".into(),
        ),
        ("average", "mean of the registered faces after aligning each to the reference by a least-squares similarity (Umeyama)".into()),
    ];
    s.push_str("| stage | what and parameters |\n|---|---|\n");
    // A guided build's model fit comes between the refit and the ICP.
    let prior = p.register_prior.as_ref().map(|m| {
        (
            "prior",
            format!(
                "the shape model `{}` (blake3 `{}`) fitted to the scan after the refit, pose and coefficients together under a Gaussian prior (docs/registration.md#model-guided-registration): {}",
                {
                    // The model's last three path parts: no builder's
                    // absolute path in a card.
                    let parts: Vec<String> = m
                        .path
                        .iter()
                        .rev()
                        .take(3)
                        .map(|c| c.to_string_lossy().into_owned())
                        .collect();
                    parts.into_iter().rev().collect::<Vec<_>>().join("/")
                },
                m.blake3.0,
                j(serde_json::to_value(&reg.prior))
            ),
        )
    });
    for (n, w) in stages {
        if n == "icp" {
            if let Some((pn, pw)) = &prior {
                let _ = writeln!(s, "| {pn} | {} |", cell(pw));
            }
        }
        let _ = writeln!(s, "| {n} | {} |", cell(&w));
    }
    let _ = writeln!(
        s,
        "\n**Reference face:** `{}`, {} vertices and {} triangles{}; its landmarks from `{}`. Its vertex count and order define the corpus topology.",
        p.reference_mesh.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        reference.n_vertices(),
        reference.n_triangles(),
        ref_entry.map_or_else(String::new, |e| format!(" (blake3 `{}`)", e.blake3)),
        p.reference_landmarks.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
    );
    let _ = writeln!(
        s,
        "\n**Split:** a face's split is a seeded hash of (seed {}, face id) with a test share of {}, so adding faces never moves others.",
        p.split.seed,
        fmt_sig(p.split.test_fraction)
    );
    s.push_str("\n<details><summary>Every resolved parameter (as recorded in manifest.json)</summary>\n\n| parameter | value |\n|---|---|\n");
    let mut rows = Vec::new();
    super::changelog::for_each_leaf("", i.parameters, &mut |k, v| {
        rows.push((
            k,
            match v {
                serde_json::Value::String(t) => t.clone(),
                other => other.to_string(),
            },
        ))
    });
    for (k, v) in rows {
        let _ = writeln!(s, "| `{k}` | `{}` |", cell(&v));
    }
    s.push_str("\n</details>\n\n<details><summary>The recipe</summary>\n\n```toml\n");
    let recipe = std::fs::read_to_string(i.release_dir.join("recipe.toml")).unwrap_or_default();
    s.push_str(recipe.trim_end());
    s.push_str("\n```\n\n</details>");
    Ok(s)
}

fn sources_section(i: &CardInput, warnings: &mut Vec<String>) -> String {
    let mut s = String::new();
    let license = i.license();
    if license == "unknown" {
        let where_ = meta::candidates(&i.plan.recipe_path)
            .first()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        warnings.push(format!(
            "no licence stated: the card says `unknown`; set `license` in {where_} (schemas/release.md)"
        ));
        let _ = writeln!(
            s,
            "**Licence of this release: not stated (`unknown`).** Whoever publishes it must state one in the release metadata (`license` in `{}`, see facecorpus's `schemas/release.md`) that the sources' terms allow; until then, treat the data as all rights reserved.\n",
            where_
        );
    } else {
        let _ = writeln!(
            s,
            "**Licence of this release:** `{license}`{}.\n",
            i.meta
                .license_details
                .as_ref()
                .map_or_else(String::new, |d| format!(" ({d})"))
        );
    }
    if i.synthetic() {
        s.push_str("| source | licence | note |\n|---|---|---|\n");
        let _ = writeln!(
            s,
            "| facecorpus synthetic face generator (built in) | that of this release | procedurally generated faces, seed {}; no real subjects |",
            i.plan.synth.seed
        );
    }
    if !i.meta.sources.is_empty() {
        if !i.synthetic() {
            s.push_str("| source | licence | where |\n|---|---|---|\n");
        }
        for src in &i.meta.sources {
            let lic = src.license.clone().unwrap_or_else(|| "not stated".into());
            let url = src.url.clone().unwrap_or_else(|| "-".into());
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                cell(&src.name),
                cell(&lic),
                cell(&url)
            );
            if src.license.is_none() {
                warnings.push(format!("source `{}` states no licence", src.name));
            }
        }
    } else if !i.synthetic() {
        warnings.push("no sources named: add [[source]] entries to the release metadata".into());
        s.push_str("The release metadata names no sources. The scans' origin, licence and terms of use are therefore not stated here; add `[[source]]` entries to the release metadata (facecorpus `schemas/release.md`).\n");
    }
    s.push_str("\nThe registered meshes are derived from the source scans: the sources' licences and terms bind them too.");
    s.trim_end().to_string()
}

fn subjects_section(i: &CardInput) -> String {
    let mut s = String::new();
    if i.synthetic() {
        s.push_str("There are no subjects: every face was generated by a program from random shape parameters, and none was scanned from or modelled on a person. No consent was needed.\n\n");
    } else if i.meta.sources.is_empty() {
        s.push_str("Not stated: the release metadata names no sources, so who the subjects are and what they consented to is unknown here. Do not publish or use this corpus until it is.\n\n");
    } else {
        s.push_str("| source | subjects | consent |\n|---|---|---|\n");
        for src in &i.meta.sources {
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                cell(&src.name),
                cell(
                    src.subjects
                        .as_deref()
                        .unwrap_or("not stated by the source metadata")
                ),
                cell(
                    src.consent
                        .as_deref()
                        .unwrap_or("not stated by the source metadata")
                )
            );
        }
        s.push('\n');
    }
    s.push_str("**Face geometry is biometric data.** The 3D shape of a face can identify the person it belongs to. Under the EU and UK GDPR, biometric data processed to identify a person is a special category of personal data (article 9), and laws such as Illinois' Biometric Information Privacy Act regulate face geometry explicitly. Use real-face corpora only within their sources' terms and their subjects' consent, do not try to identify the subjects or link the faces to other data about them, and do not redistribute them beyond what the sources allow.");
    if i.synthetic() {
        s.push_str(" These synthetic faces are not anyone's, but a corpus built with the same recipe from real scans would be.");
    }
    s
}

fn splits_section(i: &CardInput) -> String {
    let mut by: BTreeMap<(u8, String), (usize, usize)> = BTreeMap::new();
    for f in &i.corpus.faces {
        let e = by.entry(split_order(&f.split)).or_default();
        if f.ok() {
            e.0 += 1;
        } else {
            e.1 += 1;
        }
    }
    let mut s = String::from("| split | faces | registered | rejected |\n|---|---|---|---|\n");
    let (mut a, mut b) = (0, 0);
    for ((_, name), (ok, rej)) in &by {
        let _ = writeln!(s, "| {name} | {} | {ok} | {rej} |", ok + rej);
        a += ok;
        b += rej;
    }
    let _ = writeln!(s, "| **all** | {} | {a} | {b} |", a + b);
    let mut rows: Vec<&SplitFile> = i.splits.iter().collect();
    rows.sort_by_key(|f| (f.table.clone(), split_order(&f.split)));
    s.push_str("\nRows per split file:\n\n| file | rows |\n|---|---|\n");
    for f in rows {
        let _ = writeln!(s, "| `{}` | {} |", f.path, f.rows);
    }
    s.push_str("\nRejected scans keep their row in `faces` (with `status = rejected` and the reason) and have no rows in the other tables.");
    if let Some(w) = i.withheld {
        let _ = write!(
            s,
            "\n\n**The test split is withheld.** Its {} registered faces' scans are in `scans/` (byte for byte as they were read, in their own frame and units), but their registered shapes, meshes and landmarks are not published: the {} withheld files ({}) are kept in a sealed folder whose `manifest.json` has blake3 `{}` (also in this release's `manifest.json`), which `build-corpus score` reads to score submissions. The corpus's own `shapes.parquet` and `landmarks.parquet` (which hold every face) are withheld with them: the train split's are in `data/shapes/train.parquet` and `data/landmarks/train.parquet`. The average face, the figures and the aggregate tables were computed over every face, the test faces included.",
            w.faces,
            w.files.len(),
            w.files.iter().map(|f| format!("`{f}`")).take(4).collect::<Vec<_>>().join(", ")
                + if w.files.len() > 4 { ", …" } else { "" },
            w.manifest_blake3
        );
    }
    s
}

fn landmark_section(i: &CardInput) -> String {
    let c = i.corpus;
    let mut s = String::new();
    match std::fs::read_to_string(c.dir.join("landmark_accuracy.md")) {
        Ok(md) if i.plan.detects() => {
            // The table without its title: the card gives its own heading.
            let body: String = md
                .lines()
                .skip_while(|l| l.starts_with('#') || l.is_empty())
                .collect::<Vec<_>>()
                .join("\n");
            let _ = writeln!(
                s,
                "The landmarks were detected automatically (`origin = detected` in `landmarks.parquet`): the thesis's expert rules for 10 landmarks and trained classifiers for the eye corners and nostrils (`landmark-model.json`, blake3 in the corpus manifest's inputs). The registration used the detected landmarks named in the recipe's `landmarks.registration`.\n\n### Landmark detection accuracy\n\nDistance between the detected landmark and the scan's landmark file (mm), per split (`landmark_accuracy.parquet`; thesis tables 3.1 and 4.2):\n\n{body}\n"
            );
        }
        _ if i.plan.detects() => {
            s.push_str("The landmarks were detected automatically (`origin = detected` in `landmarks.parquet`); no scan had a landmark file to measure the detection against.\n\n");
        }
        _ => {
            s.push_str("The landmarks of this corpus are those of each scan's landmark file (`origin = file` in `landmarks.parquet`); automatic detection was not used (`landmarks.source = \"file\"`).\n\n");
        }
    }
    s.push_str("### Landmark transfer error of the registration\n\nFor every registered face, the distance from where the reference's landmark lands on the registered face (`origin = registered`) to the scan's own landmark of the same name (mm). It tells how well the registration keeps the landmarks in place, not how well landmarks are found.\n\n");
    let mut by: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for e in &c.landmark_errors {
        by.entry(e.landmark.as_str()).or_default().push(e.error_mm);
    }
    if by.is_empty() {
        s.push_str("No registered landmarks in this corpus.\n");
    } else {
        s.push_str("| landmark | n | mean | sd | median | p95 | max | within 2 mm | within 5 mm |\n|---|---|---|---|---|---|---|---|---|\n");
        let mut order: Vec<&str> = LandmarkName::ALL
            .iter()
            .map(|n| n.as_str())
            .filter(|n| by.contains_key(n))
            .collect();
        for k in by.keys() {
            if !order.contains(k) {
                order.push(k);
            }
        }
        let mut all = Vec::new();
        for name in order {
            let v = &by[name];
            all.extend_from_slice(v);
            if let Some(m) = summary(v.iter().copied()) {
                let _ = writeln!(
                    s,
                    "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    m.n,
                    mm(m.mean),
                    mm(m.sd),
                    mm(m.median),
                    mm(m.p95),
                    mm(m.max),
                    pct(share_within(v, 2.0)),
                    pct(share_within(v, 5.0))
                );
            }
        }
        if let Some(m) = summary(all.iter().copied()) {
            let _ = writeln!(
                s,
                "| **all** | {} | {} | {} | {} | {} | {} | {} | {} |",
                m.n,
                mm(m.mean),
                mm(m.sd),
                mm(m.median),
                mm(m.p95),
                mm(m.max),
                pct(share_within(&all, 2.0)),
                pct(share_within(&all, 5.0))
            );
        }
    }
    if c.has_truth() {
        s.push_str("\n### Correspondence error against dense ground truth\n\nThese scans come with dense ground truth (the true position of every reference vertex on the face). Per face, the error is the distance from each registered vertex to its true position, over the reference vertices whose true position lies within 2 mm of the scan (`truth_covered_vertices`); the table summarises the faces' values (mm).\n\n| split | faces | mean of face means | median of face means | largest face mean | mean of face p95 | largest face max |\n|---|---|---|---|---|---|---|\n");
        let mut groups: BTreeMap<(u8, String), Vec<&super::read::FaceRow>> = BTreeMap::new();
        for f in c.ok_faces().filter(|f| f.truth[0].is_some()) {
            groups.entry(split_order(&f.split)).or_default().push(f);
            groups.entry((9, "all".into())).or_default().push(f);
        }
        for ((_, name), fs) in &groups {
            let means: Vec<f64> = fs.iter().filter_map(|f| f.truth[0]).collect();
            let p95: Vec<f64> = fs.iter().filter_map(|f| f.truth[2]).collect();
            let max = fs
                .iter()
                .filter_map(|f| f.truth[3])
                .fold(f64::NAN, f64::max);
            if let (Some(m), Some(p)) =
                (summary(means.iter().copied()), summary(p95.iter().copied()))
            {
                let label = if name == "all" {
                    "**all**".to_string()
                } else {
                    name.clone()
                };
                let _ = writeln!(
                    s,
                    "| {label} | {} | {} | {} | {} | {} | {} |",
                    m.n,
                    mm(m.mean),
                    mm(m.median),
                    mm(m.max),
                    mm(p.mean),
                    mm(max)
                );
            }
        }
    }
    s.trim_end().to_string()
}

fn registration_section(i: &CardInput) -> String {
    let c = i.corpus;
    let mut s = String::from("Final distance from the registered vertices to the scan surface, per face, over the vertices that lie over the scan (`distance_*_mm` in `faces.parquet`), summarised over the registered faces (mm). A small distance says the registered face lies on the scan; it does not say that its vertices sit at the right anatomical points (see the correspondence error above where ground truth exists).\n\n| per-face statistic | mean over faces | median | smallest | largest |\n|---|---|---|---|---|\n");
    let names = ["mean", "median", "95th percentile", "max"];
    for (k, n) in names.iter().enumerate() {
        if let Some(m) = summary(c.ok_faces().filter_map(|f| f.distance[k])) {
            let _ = writeln!(
                s,
                "| {n} | {} | {} | {} | {} |",
                mm(m.mean),
                mm(m.median),
                mm(m.min),
                mm(m.max)
            );
        }
    }
    if let Some(m) = summary(
        c.ok_faces()
            .filter_map(|f| f.distance_vertices.map(f64::from)),
    ) {
        let nv = c.manifest.reference_vertices.max(1) as f64;
        let _ = writeln!(
            s,
            "\nThe distance is taken over {:.0} of the {} reference vertices per face on average ({}); the others lie beyond the scan's border.",
            m.mean,
            c.manifest.reference_vertices,
            pct(m.mean / nv)
        );
    }
    // Per step.
    let mut by: BTreeMap<u32, (String, Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for st in &c.steps {
        let e = by.entry(st.step).or_insert_with(|| {
            let label = match st.phase.as_str() {
                "icp" => format!("icp {}", st.icp_iteration),
                p => p.to_string(),
            };
            (label, Vec::new(), Vec::new())
        });
        e.1.push(st.distance_mean);
        if let Some(t) = st.truth_mean {
            e.2.push(t);
        }
    }
    if !by.is_empty() {
        let truth = by.values().any(|v| !v.2.is_empty());
        s.push_str("\nAfter each registration step (thesis figure 5.4; `iterations.parquet`), the per-face mean distance summarised over faces (mm):\n\n");
        if truth {
            s.push_str("| step | faces | median distance | mean distance | largest | median truth error | mean truth error |\n|---|---|---|---|---|---|---|\n");
        } else {
            s.push_str("| step | faces | median distance | mean distance | largest |\n|---|---|---|---|---|\n");
        }
        for (label, d, t) in by.values() {
            if let Some(m) = summary(d.iter().copied()) {
                let _ = write!(
                    s,
                    "| {label} | {} | {} | {} | {} |",
                    m.n,
                    mm(m.median),
                    mm(m.mean),
                    mm(m.max)
                );
                if truth {
                    match summary(t.iter().copied()) {
                        Some(tm) => {
                            let _ = write!(s, " {} | {} |", mm(tm.median), mm(tm.mean));
                        }
                        None => s.push_str(" - | - |"),
                    }
                }
                s.push('\n');
            }
        }
    }
    s.trim_end().to_string()
}

fn timing_section(i: &CardInput) -> String {
    let c = i.corpus;
    if c.timings.is_empty() {
        return "No timings were recorded.".into();
    }
    let mut s = String::from("Wall time per face and stage (`corpus/timings.parquet`, thesis figure 5.5), in milliseconds, on the machine that built the corpus; a stage reused from the cache keeps the time of the build that computed it. Times vary between runs and machines and are not part of the corpus manifest.\n\n| stage | faces | mean | median | max | total (s) |\n|---|---|---|---|---|---|\n");
    let mut by: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let mut per_face: BTreeMap<&str, f64> = BTreeMap::new();
    for t in &c.timings {
        if t.ms.is_finite() {
            by.entry(t.stage.as_str()).or_default().push(t.ms);
            *per_face.entry(t.face.as_str()).or_default() += t.ms;
        }
    }
    let mut order: Vec<&str> = stage_names()
        .into_iter()
        .filter(|n| by.contains_key(n))
        .collect();
    for k in by.keys() {
        if !order.contains(k) {
            order.push(k);
        }
    }
    for st in order {
        if let Some(m) = summary(by[st].iter().copied()) {
            let _ = writeln!(
                s,
                "| {st} | {} | {} | {} | {} | {:.2} |",
                m.n,
                fmt_sig(m.mean),
                fmt_sig(m.median),
                fmt_sig(m.max),
                m.mean * m.n as f64 / 1000.0
            );
        }
    }
    if let Some(m) = summary(per_face.values().copied()) {
        let _ = writeln!(
            s,
            "| **all stages, per face** | {} | {} | {} | {} | {:.2} |",
            m.n,
            fmt_sig(m.mean),
            fmt_sig(m.median),
            fmt_sig(m.max),
            m.mean * m.n as f64 / 1000.0
        );
    }
    s.trim_end().to_string()
}

fn figures_section(i: &CardInput) -> String {
    let mut s = String::new();
    for f in i.figures {
        let _ = writeln!(
            s,
            "![{}]({})\n\n*{}*\n",
            cell(&f.caption),
            f.spec.file,
            f.caption
        );
    }
    s.trim_end().to_string()
}

fn rejected_section(i: &CardInput) -> String {
    let rej: Vec<&super::read::FaceRow> = i.corpus.faces.iter().filter(|f| !f.ok()).collect();
    if rej.is_empty() {
        return "None: every scan was registered.".into();
    }
    let mut s = format!(
        "{} scan(s) could not be processed. They keep a row in `faces.parquet` with `status = rejected`; the reason names the file, the place in it and what was expected.\n\n| face | source | reason |\n|---|---|---|\n",
        rej.len()
    );
    for f in rej {
        let _ = writeln!(
            s,
            "| `{}` | `{}` | {} |",
            f.face,
            cell(&f.source),
            cell(f.reason.as_deref().unwrap_or("not recorded"))
        );
    }
    s.trim_end().to_string()
}

fn limitations_section(i: &CardInput) -> String {
    let mut items: Vec<String> = vec![
        if i.plan.detects() {
            "The landmarks that drive the registration were detected automatically; their errors (see the landmark accuracy table) carry into the correspondence, and faces whose landmarks failed the checks are not in the corpus.".into()
        } else {
            "The landmarks that drive the registration come from landmark files; errors in those files carry into the correspondence.".into()
        },
        "The surface distance is small by construction (the ICP pulls vertices onto the scan) and is taken only over vertices that lie over the scan; it is not a measure of correspondence accuracy. Away from the landmarks, vertices can slide along smooth regions of the surface (cheeks, forehead) without changing it.".into(),
        "Reference vertices beyond a scan's border have no surface to land on: their positions there are extrapolated by the spline and the smoothed ICP motion, and `distance_mm` is null for them.".into(),
        "The average face is a plain mean after a similarity alignment of each face to the reference; it is not a statistical shape model.".into(),
        "Timings are wall times of one machine and vary between runs; use them for proportions between stages, not as benchmarks.".into(),
    ];
    if i.synthetic() {
        items.push("The faces are synthetic: their shape variation, noise and artefacts follow a simple generator and a virtual scanner, not a human population or a real scanner. Results on them do not transfer to real scans without checking.".into());
    } else {
        items.push("The population is that of the sources; no claim is made that it represents any wider population (see the sources' own descriptions of their subjects).".into());
    }
    if i.corpus.faces.iter().any(|f| !f.ok()) {
        items.push("Rejected scans are missing from the registered tables, which may bias the corpus toward scans that are easy to process.".into());
    }
    items.extend(i.meta.limitations.iter().cloned());
    items
        .iter()
        .map(|t| format!("- {t}"))
        .collect::<Vec<_>>()
        .join("\n")
}

fn loading_section(i: &CardInput) -> String {
    let nv = i.corpus.manifest.reference_vertices;
    format!(
        r#"With pandas (or polars) from this folder:

```python
import numpy as np
import pandas as pd

faces = pd.read_parquet("corpus/faces.parquet")           # one row per scan
shapes = pd.read_parquet("data/shapes/train.parquet")     # registered vertices, train split
ids = shapes["face"].unique()                             # faces in id order
X = shapes[["x", "y", "z"]].to_numpy().reshape(len(ids), -1, 3)   # (faces, {nv}, 3), mm

def read_off(path):
    """Vertices and triangles of an OFF file written by facecorpus."""
    t = open(path).read().split()
    nv, nf = int(t[1]), int(t[2])
    v = np.array(t[4:4 + 3 * nv], dtype=float).reshape(nv, 3)
    f = np.array(t[4 + 3 * nv:], dtype=int).reshape(nf, 4)[:, 1:]
    return v, f

_, triangles = read_off("corpus/reference.off")          # the shared topology
average, _ = read_off("corpus/average.off")
```

With the Hugging Face `datasets` library, from this folder or from the Hub (each table is a configuration: `faces`, `shapes`, `landmarks`, `iterations`):

```python
from datasets import load_dataset
shapes = load_dataset("parquet", data_files={{{files}}})
# or, once uploaded: load_dataset("<owner>/<name>", "shapes")
```"#,
        files = if i.withheld.is_some() {
            r#""train": "data/shapes/train.parquet""#
        } else {
            r#""train": "data/shapes/train.parquet", "test": "data/shapes/test.parquet""#
        }
    )
}

fn benchmark_section(i: &CardInput) -> String {
    let mut s = String::from("This release is also a benchmark: `build-corpus score` scores a method's output on the test split against it, the same way for everyone (the protocol is `docs/benchmark.md` in facecorpus's repository).\n\n**How to submit.** Run your method on each test face and write one file per face, named by its id (`faces.parquet`'s `face`), into one folder: a mesh in the reference's topology (`corpus/reference.off`'s vertices in order) for `correspondence`, a landmark file for `landmarks`, any mesh plus a landmark file on it for `reconstruction`. Then:\n\n```sh\nbuild-corpus score path/to/this/release --submission my-method/ --task correspondence --json score.json\n```\n\nCoordinates are in the corpus frame (canonical axes, mm), or in each scan's own frame and units with `--frame input`.");
    if i.withheld.is_some() {
        s.push_str(" The test split's answers are sealed (see Splits and counts): the scans to run a method on are in `scans/`, and only the holder of the sealed folder can score the test split; anyone can score the train split (`--split train`).");
    }
    let Some(b) = i.baselines else {
        s.push_str("\n\nThis release was made without baselines (`--no-baselines`).");
        return s;
    };
    if !b.baselines.is_empty() {
        let truth = b.baselines.iter().any(|x| x.truth_score.is_some());
        s.push_str(&format!(
            "\n\n**Baselines** on the test split (mm; the corpus's own registration scores 0 against itself by construction{}):\n\n| baseline | task | faces | mean | median | p95 | within 2 mm |{} what |\n|---|---|---:|---:|---:|---:|---:|{}---|\n",
            if truth { "; *against truth*: the same submission scored against the dense truth, where the corpus itself is at the `dense truth` row's mean" } else { "" },
            if truth { " mean against truth |" } else { "" },
            if truth { "---:|" } else { "" },
        ));
        for x in &b.baselines {
            let o = &x.score.overall;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.1} % |{} {} |",
                x.name,
                x.score.task.as_str(),
                x.score.faces.len(),
                o.mean_mm,
                o.median_mm,
                o.p95_mm,
                100.0 * o.within_2mm,
                match (&x.truth_score, truth) {
                    (Some(t), _) => format!(" {:.2} |", t.overall.mean_mm),
                    (None, true) => " – |".to_string(),
                    (None, false) => String::new(),
                },
                x.description
            );
        }
        s.push_str(
            "\nEvery score is in `benchmark/baselines.json` (per region, landmark and face).",
        );
    }
    for n in &b.notes {
        let _ = write!(s, "\n\nLeft out: {n}.");
    }
    s
}

fn model_section(i: &CardInput) -> String {
    use crate::corpus::shape;
    let Some((info, rows)) = i.model else {
        return "This corpus has no shape model (`[model] enabled = false`, or fewer than 3 registered train faces).".into();
    };
    let pct = |s: &str| {
        info.components_for.get(s).copied().flatten().map_or_else(
            || format!("more than {}", info.components),
            |k| k.to_string(),
        )
    };
    let alignment = match info.params.alignment {
        crate::geometry::tps::Alignment::Rigid => {
            "a rigid Procrustes alignment (sizes stay in the model)"
        }
        crate::geometry::tps::Alignment::Similarity => {
            "a similarity Procrustes alignment (one scale taken out of every face)"
        }
    };
    let vertices = if info.vertex_set == "face" {
        format!(
            "the {} vertices of the face regions (not the back of the head, the neck or the ears)",
            info.vertices
        )
    } else {
        format!("all {} reference vertices", info.vertices)
    };
    let mut s = format!(
        "`corpus/model/` holds a principal-component shape model of the {} registered train faces: a mean face and {} orthonormal components over {vertices}, after {alignment}, in millimetres (`shape-model.npz`, loads with `numpy.load`; `quality.parquet`; `model.json`). 90, 95 and 99 % of the variance are in {}, {} and {} components.\n\nIts quality, as the morphable-model literature reports it (Styner et al. 2003): **generalisation**, the mean vertex error of held-out faces ({}, {} faces) projected on the first *k* components; **specificity**, the mean vertex distance of {} random model faces to their nearest train face (mm, mean ± sd):\n\n{}",
        info.train_faces.len(),
        info.components,
        pct("0.90"),
        pct("0.95"),
        pct("0.99"),
        info.generalisation.method,
        info.generalisation.faces.len(),
        info.specificity_samples,
        shape::markdown(rows, &shape::table_counts(info))
    );
    s.push_str("\n```python\nimport numpy as np\nm = np.load(\"corpus/model/shape-model.npz\")\nb = np.random.default_rng(0).standard_normal(len(m[\"variances\"])) * np.sqrt(m[\"variances\"])\nface = m[\"mean\"] + np.tensordot(b, m[\"components\"], axes=1)   # a random face, (V, 3) mm\n```");
    if info.train_faces.len() < 50 {
        s.push_str(&format!("\n\nWith {} train faces the model spans at most {} directions: it describes these faces, not a population.", info.train_faces.len(), info.train_faces.len() - 1));
    }
    s
}

fn integrity_section(i: &CardInput) -> String {
    format!(
        "`manifest.json` lists every file of this release with its blake3 and size, the version ({}), the version it follows ({}), the tool version and the blake3 of `corpus/manifest.json` (`{}`), which in turn lists every input scan, landmark and truth file with its blake3. Check a copy with\n\n```sh\nbuild-corpus verify path/to/this/folder\n```\n\nwhich recomputes every hash and size and names every missing, extra or changed file (non-zero exit on any mismatch). A published version is never changed: a corrected corpus is a new version.",
        i.version,
        i.previous.unwrap_or("none"),
        i.corpus.manifest_blake3
    )
}

fn bib_key(name: &str, version: &str) -> String {
    let base: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    format!("{base}_{}", version.replace('.', "_"))
}

fn citation_section(i: &CardInput) -> String {
    let mut s = String::from("Cite this release:\n\n```bibtex\n");
    match &i.meta.citation {
        Some(c) => s.push_str(c.trim()),
        None => {
            let authors = if i.meta.authors.is_empty() {
                "{facecorpus contributors}".to_string()
            } else {
                i.meta.authors.join(" and ")
            };
            let _ = write!(
                s,
                "@misc{{{},\n  title  = {{{{{}}}: a dense-correspondence 3D face corpus, version {}}},\n  author = {{{}}},\n  note   = {{Built with facecorpus {}; recipe blake3 {}}}{}\n}}",
                bib_key(&i.plan.name, i.version),
                i.pretty_name(),
                i.version,
                authors,
                env!("CARGO_PKG_VERSION"),
                i.plan.recipe_hash,
                i.meta
                    .homepage
                    .as_ref()
                    .map_or_else(String::new, |h| format!(",\n  howpublished = {{\\url{{{h}}}}}"))
            );
        }
    }
    s.push_str("\n```\n\nand the method it follows:\n\n```bibtex\n@phdthesis{rostami2018landmarks,\n  author = {Reihaneh Rostami},\n  title  = {{3D} Shape Descriptor-Based Facial Landmark Detection: A Machine Learning Approach},\n  school = {University of Wisconsin--Milwaukee},\n  year   = {2018}\n}\n```");
    let cites: Vec<&meta::Source> = i
        .meta
        .sources
        .iter()
        .filter(|s| s.citation.is_some())
        .collect();
    if !cites.is_empty() {
        s.push_str("\n\nand the sources:\n");
        for src in cites {
            let _ = write!(
                s,
                "\n```bibtex\n{}\n```\n",
                src.citation.as_deref().unwrap_or("").trim()
            );
        }
    }
    s.trim_end().to_string()
}

/// Fills the template; returns the card and the warnings for the release's author.
pub fn render(template: &str, template_name: &str, i: &CardInput) -> Result<(String, Vec<String>)> {
    let mut warnings = Vec::new();
    let n_ok = i.corpus.ok_faces().count();
    let mut v: BTreeMap<&str, String> = BTreeMap::new();
    v.insert("front_matter", front_matter(i));
    v.insert("pretty_name", i.pretty_name());
    v.insert("version", i.version.to_string());
    v.insert(
        "previous",
        i.previous.unwrap_or("none, first release").to_string(),
    );
    v.insert("tool_version", env!("CARGO_PKG_VERSION").to_string());
    v.insert("license", format!("`{}`", i.license()));
    v.insert(
        "faces_line",
        format!(
            "{} scans: {n_ok} registered, {} rejected",
            i.corpus.faces.len(),
            i.corpus.faces.len() - n_ok
        ),
    );
    v.insert("changes_line", i.changelog.one_line());
    v.insert("summary", summary_section(i)?);
    v.insert("contents", contents_section(i));
    v.insert("how_made", how_made_section(i)?);
    v.insert("sources", sources_section(i, &mut warnings));
    v.insert("subjects", subjects_section(i));
    v.insert("splits", splits_section(i));
    v.insert("landmarks", landmark_section(i));
    v.insert("registration", registration_section(i));
    v.insert("benchmark", benchmark_section(i));
    v.insert("model", model_section(i));
    v.insert("timing", timing_section(i));
    v.insert("figures", figures_section(i));
    v.insert("rejected", rejected_section(i));
    v.insert("limitations", limitations_section(i));
    v.insert("loading", loading_section(i));
    v.insert("integrity", integrity_section(i));
    v.insert("citation", citation_section(i));
    Ok((fill(template, template_name, &v)?, warnings))
}

/// Replaces every `{{name}}` of `template` by `values[name]`; an unknown
/// name is an error naming the template and the line.
pub fn fill(
    template: &str,
    template_name: &str,
    values: &BTreeMap<&str, String>,
) -> Result<String> {
    let mut out = String::with_capacity(template.len() * 4);
    let mut rest = template;
    let mut line = 1;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        line += rest[..start].matches('\n').count();
        let after = &rest[start + 2..];
        let Some(end) = after.find("}}") else {
            return Err(Error::format(
                Path::new(template_name),
                Location::Line(line),
                "`}}` closing the placeholder",
                "the end of the template",
                "close it or remove the `{{`",
            ));
        };
        let name = after[..end].trim();
        let value = values.get(name).ok_or_else(|| {
            Error::format(
                Path::new(template_name),
                Location::Line(line),
                format!("one of the placeholders {}", PLACEHOLDERS.join(", ")),
                format!("`{{{{{name}}}}}`"),
                "see schemas/release.md",
            )
        })?;
        out.push_str(value);
        rest = &after[end + 2..];
    }
    out.push_str(rest);
    Ok(out)
}

fn sha256_file(path: &Path) -> Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let k = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn croissant_type(t: &arrow::datatypes::DataType) -> &'static str {
    use arrow::datatypes::DataType as D;
    match t {
        D::Utf8 | D::LargeUtf8 | D::Utf8View => "sc:Text",
        D::Float16 | D::Float32 | D::Float64 => "sc:Float",
        D::Boolean => "sc:Boolean",
        _ => "sc:Integer",
    }
}

/// The Croissant 1.0 JSON-LD description of the release's tables.
pub fn croissant(i: &CardInput) -> Result<String> {
    use serde_json::json;
    let context = json!({
        "@language": "en",
        "@vocab": "https://schema.org/",
        "citeAs": "cr:citeAs",
        "column": "cr:column",
        "conformsTo": "dct:conformsTo",
        "cr": "http://mlcommons.org/croissant/",
        "data": {"@id": "cr:data", "@type": "@json"},
        "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
        "dct": "http://purl.org/dc/terms/",
        "equivalentProperty": "cr:equivalentProperty",
        "examples": {"@id": "cr:examples", "@type": "@json"},
        "extract": "cr:extract",
        "field": "cr:field",
        "fileObject": "cr:fileObject",
        "fileProperty": "cr:fileProperty",
        "fileSet": "cr:fileSet",
        "format": "cr:format",
        "includes": "cr:includes",
        "isLiveDataset": "cr:isLiveDataset",
        "jsonPath": "cr:jsonPath",
        "key": "cr:key",
        "md5": "cr:md5",
        "parentField": "cr:parentField",
        "path": "cr:path",
        "rai": "http://mlcommons.org/croissant/RAI/",
        "recordSet": "cr:recordSet",
        "references": "cr:references",
        "regex": "cr:regex",
        "repeated": "cr:repeated",
        "replace": "cr:replace",
        "samplingRate": "cr:samplingRate",
        "sc": "https://schema.org/",
        "separator": "cr:separator",
        "source": "cr:source",
        "subField": "cr:subField",
        "transform": "cr:transform"
    });
    let mut distribution = Vec::new();
    let mut record_sets = Vec::new();
    for table in super::SPLIT_TABLES {
        let rel = format!("corpus/{table}.parquet");
        let p = i.release_dir.join(&rel);
        if !p.is_file() {
            continue;
        }
        let size = std::fs::metadata(&p).map_err(|e| Error::io(&p, e))?.len();
        distribution.push(json!({
            "@type": "cr:FileObject",
            "@id": rel,
            "name": rel,
            "description": format!("the `{table}` table of the whole corpus"),
            "contentUrl": rel,
            "contentSize": format!("{size} B"),
            "encodingFormat": "application/x-parquet",
            "sha256": sha256_file(&p)?,
        }));
        let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
        let schema = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(|e| Error::invalid(p.display().to_string(), e.to_string()))?
            .schema()
            .clone();
        let fields: Vec<serde_json::Value> = schema
            .fields()
            .iter()
            .map(|fd| {
                json!({
                    "@type": "cr:Field",
                    "@id": format!("{table}/{}", fd.name()),
                    "name": fd.name(),
                    "dataType": croissant_type(fd.data_type()),
                    "source": {"fileObject": {"@id": rel}, "extract": {"column": fd.name()}},
                })
            })
            .collect();
        record_sets.push(json!({
            "@type": "cr:RecordSet",
            "@id": table,
            "name": table,
            "description": format!("rows of {table}.parquet (schemas/tables.md of facecorpus)"),
            "field": fields,
        }));
    }
    for f in i.splits {
        let p = i.release_dir.join(&f.path);
        let size = std::fs::metadata(&p).map_err(|e| Error::io(&p, e))?.len();
        distribution.push(json!({
            "@type": "cr:FileObject",
            "@id": f.path,
            "name": f.path,
            "description": format!("the `{}` split of the `{}` table ({} rows)", f.split, f.table, f.rows),
            "contentUrl": f.path,
            "contentSize": format!("{size} B"),
            "encodingFormat": "application/x-parquet",
            "sha256": sha256_file(&p)?,
        }));
    }
    let mut keywords = vec![
        "3D faces",
        "dense correspondence",
        "mesh registration",
        "biometrics",
    ];
    if i.synthetic() {
        keywords.push("synthetic");
    }
    let mut doc = json!({
        "@context": context,
        "@type": "sc:Dataset",
        "conformsTo": "http://mlcommons.org/croissant/1.0",
        "name": i.pretty_name(),
        "description": summary_section(i)?.replace("**", ""),
        "version": i.version,
        "license": i.license(),
        "keywords": keywords,
        "isLiveDataset": false,
        "citeAs": citation_section(i),
        "distribution": distribution,
        "recordSet": record_sets,
    });
    if let Some(h) = &i.meta.homepage {
        doc["url"] = json!(h);
    }
    if let Some(d) = &i.meta.date {
        doc["datePublished"] = json!(d);
    }
    doc["rai:dataCollection"] = json!(if i.synthetic() {
        "Procedurally generated by the facecorpus synthetic face generator and scanned by its virtual laser scanner; no real subjects."
    } else {
        "Face scans from the sources named in the data card, registered to one reference face by facecorpus (landmark TPS, refit and normal-ray ICP)."
    });
    doc["rai:personalSensitiveInformation"] = json!(if i.synthetic() {
        "None: synthetic faces. A corpus built the same way from real scans would hold face geometry, which is biometric data."
    } else {
        "Face geometry is biometric data: it can identify the subjects. Use it only within the sources' terms and the subjects' consent."
    });
    if !i.meta.authors.is_empty() {
        doc["creator"] = i
            .meta
            .authors
            .iter()
            .map(|a| json!({"@type": "sc:Person", "name": a}))
            .collect();
    }
    serde_json::to_string_pretty(&doc).map_err(|e| Error::invalid("croissant.json", e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_replaces_names_and_rejects_unknown_ones_with_their_line() {
        let mut v = BTreeMap::new();
        v.insert("version", "1.2.3".to_string());
        assert_eq!(
            fill("v{{version}} / {{ version }}", "t.md", &v).unwrap(),
            "v1.2.3 / 1.2.3"
        );
        let e = fill("a\nb\n{{nope}}\n", "t.md", &v)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.md") && e.contains("line 3") && e.contains("nope"),
            "{e}"
        );
    }

    #[test]
    fn the_built_in_template_uses_only_known_names() {
        let v: BTreeMap<&str, String> = PLACEHOLDERS.iter().map(|p| (*p, String::new())).collect();
        fill(TEMPLATE, "data-cards/template.md", &v).unwrap();
        for p in PLACEHOLDERS {
            assert!(TEMPLATE.contains(&format!("{{{{{p}}}}}")), "{p} unused");
        }
    }

    #[test]
    fn size_categories_follow_the_hub_bins() {
        assert_eq!(size_category(24), "n<1K");
        assert_eq!(size_category(1000), "1K<n<10K");
    }
}
