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

mod croissant;
mod input;
mod results;
mod sections;

pub use croissant::croissant;
pub use input::{CardInput, SplitFile};
use results::{
    benchmark_section, landmark_section, model_section, registration_section, timing_section,
};
use sections::{
    citation_section, contents_section, figures_section, front_matter, how_made_section,
    integrity_section, limitations_section, loading_section, rejected_section, sources_section,
    splits_section, subjects_section, summary_section,
};

use crate::error::{Error, Location, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// The built-in template, `data-cards/template.md`.
pub const TEMPLATE: &str = include_str!("../../../data-cards/template.md");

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

#[cfg(test)]
mod tests {
    use super::input::size_category;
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
