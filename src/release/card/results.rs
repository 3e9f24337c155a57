//! The card's sections of measured results: landmark and registration
//! accuracy, timings, the benchmark against other tools and the shape
//! model's quality.

use super::input::{mm, pct, split_order, CardInput};
use crate::anatomy::LandmarkName;
use crate::release::figures::stage_names;
use crate::release::plot::fmt_sig;
use crate::stats::{share_within, summary};
use std::collections::BTreeMap;
use std::fmt::Write as _;

pub(super) fn landmark_section(i: &CardInput) -> String {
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
        let mut groups: BTreeMap<(u8, String), Vec<&crate::release::read::FaceRow>> =
            BTreeMap::new();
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

pub(super) fn registration_section(i: &CardInput) -> String {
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

pub(super) fn timing_section(i: &CardInput) -> String {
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

pub(super) fn benchmark_section(i: &CardInput) -> String {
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

pub(super) fn model_section(i: &CardInput) -> String {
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
