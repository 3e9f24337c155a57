//! What the card is made from ([`CardInput`]: the corpus read back, its
//! plan, metadata, figures, changelog and split files) and the small
//! formatting helpers every section shares.

use crate::recipe::{InputMode, Plan};
use crate::release::changelog::Changelog;
use crate::release::figures::Figure;
use crate::release::meta::ReleaseMeta;
use crate::release::plot::fmt_sig;
use crate::release::read::Corpus;
use std::path::Path;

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
    pub withheld: Option<&'a crate::release::Withheld>,
    /// The baselines' scores (none with `--no-baselines`).
    pub baselines: Option<&'a crate::release::baselines::Baselines>,
    /// The corpus's shape model (`corpus/model/`), if it has one.
    pub model: Option<&'a (
        crate::corpus::shape::ModelInfo,
        Vec<crate::shape_model::quality::Row>,
    )>,
    /// The release folder being assembled.
    pub release_dir: &'a Path,
}

impl CardInput<'_> {
    pub(super) fn synthetic(&self) -> bool {
        self.plan.mode == InputMode::Synth
    }

    pub(super) fn pretty_name(&self) -> String {
        self.meta
            .pretty_name
            .clone()
            .unwrap_or_else(|| self.plan.name.clone())
    }

    pub(super) fn license(&self) -> String {
        self.meta
            .license
            .clone()
            .unwrap_or_else(|| "unknown".into())
    }
}

/// A YAML double-quoted scalar (JSON string syntax is valid YAML).
pub(super) fn yq(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

/// Text safe inside a Markdown table cell.
pub(super) fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

pub(super) fn mm(v: f64) -> String {
    fmt_sig(v)
}

pub(super) fn pct(v: f64) -> String {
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

pub(super) fn split_order(a: &str) -> (u8, String) {
    let rank = match a {
        "train" => 0,
        "validation" => 1,
        "test" => 2,
        _ => 3,
    };
    (rank, a.to_string())
}

/// A JSON value as plain text: strings unquoted, objects as
/// `key value, key value`.
pub(super) fn plain(v: &serde_json::Value) -> String {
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
