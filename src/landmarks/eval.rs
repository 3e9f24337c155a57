//! Landmark accuracy: detected against ground-truth landmarks, per landmark
//! and split, as in the thesis's tables 3.1 and 4.2, and per variation of
//! the stress benchmark.
//!
//! [`accuracy`] reduces per-face errors to one row per variation, landmark
//! and split (and an `all` split): count, mean, standard deviation, min and
//! max in mm, the shares within 10 and 20 mm and, for a sided landmark, the
//! share of faces where it was found on the wrong side. [`accuracy_table`]
//! lays the rows out for Parquet; [`accuracy_markdown`] writes them as a
//! Markdown table next to the thesis's own means, so a reader sees at once
//! where this implementation stands. A corpus without variations (every
//! one but the stress benchmark's, `input.mode = "stress"`) has one, the
//! empty one, and its Markdown no variation column.
//!
//! For the stress benchmark, [`variation_summary`] gives per variation the
//! faces, how many were registered, how many had a side swapped and the
//! dense correspondence error; [`stress_markdown`] writes it with a matrix
//! of landmark means per variation. The real scans are scored by
//! [`crate::single::score_real_scan`], through the one-scan detection.

use super::{LandmarkName, Landmarks};
use crate::io::parquet::{Column, Table};
use crate::mesh::dist;
use std::collections::BTreeMap;
use std::fmt::Write;

/// One landmark of one face: the distance between the detected and the
/// ground-truth position.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkError {
    /// Face id.
    pub face: String,
    /// "train" or "test".
    pub split: String,
    /// The stress variation of the face ("" outside a stress benchmark).
    pub variation: String,
    /// The landmark.
    pub landmark: LandmarkName,
    /// Distance in mm.
    pub error_mm: f64,
    /// For a sided landmark whose mirror has a ground truth too: whether
    /// the detected point lies nearer the mirror's truth than its own (the
    /// sides swapped). `None` for a midline landmark.
    pub swapped: Option<bool>,
}

/// Whether `detected` (of `name`) lies nearer the ground truth of `name`'s
/// mirror than of its own; `None` for a midline landmark or without both
/// truths.
pub fn swapped(name: LandmarkName, detected: [f64; 3], truth: &Landmarks) -> Option<bool> {
    let mirror = name.mirror();
    if mirror == name {
        return None;
    }
    let own = truth.get(name)?;
    let other = truth.get(mirror)?;
    Some(dist(detected, other) < dist(detected, own))
}

/// Every detected landmark of one face that has a ground truth, as
/// [`LandmarkError`]s.
pub fn face_errors(
    face: &str,
    split: &str,
    variation: &str,
    detected: &Landmarks,
    truth: &Landmarks,
) -> Vec<LandmarkError> {
    detected
        .0
        .iter()
        .filter_map(|(name, p)| {
            let q = truth.get(*name)?;
            Some(LandmarkError {
                face: face.into(),
                split: split.into(),
                variation: variation.into(),
                landmark: *name,
                error_mm: dist(*p, q),
                swapped: swapped(*name, *p, truth),
            })
        })
        .collect()
}

/// Accuracy of one landmark over the faces of one split.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyRow {
    /// The stress variation ("" outside a stress benchmark).
    pub variation: String,
    /// The landmark.
    pub landmark: LandmarkName,
    /// "train", "test" or "all".
    pub split: String,
    /// Faces with both a detection and a ground truth.
    pub n: usize,
    /// Mean error (mm).
    pub mean: f64,
    /// Standard deviation (mm; population, as a table of observed errors).
    pub std: f64,
    /// Smallest error (mm).
    pub min: f64,
    /// Largest error (mm).
    pub max: f64,
    /// Share within 10 mm (0..1).
    pub within_10: f64,
    /// Share within 20 mm (0..1).
    pub within_20: f64,
    /// Share of the faces where the landmark lay nearer its mirror's
    /// ground truth (0..1; `None` for a midline landmark).
    pub swapped: Option<f64>,
}

/// The thesis's mean test error for `name` (mm): table 3.1 (150 faces, no
/// split) for the expert landmarks, table 4.2's test column for the
/// trained ones.
pub fn thesis_mean(name: LandmarkName, split: &str) -> f64 {
    use LandmarkName::*;
    let (train, test) = match name {
        ForeheadTop => (2.60, 2.60),
        Nasion => (2.52, 2.52),
        Pronasal => (2.46, 2.46),
        Subnasal => (1.46, 1.46),
        CheilionRight => (0.80, 0.80),
        CheilionLeft => (0.74, 0.74),
        Pogonion => (3.72, 3.72),
        CervicalRight => (3.90, 3.90),
        CervicalLeft => (3.90, 3.90),
        CervicalCenter => (3.43, 3.43),
        // Table 4.2: "right eye right corner" is the subject's right eye's
        // outer corner, and so on.
        ExocanthionRight => (2.07, 3.15),
        EndocanthionRight => (0.65, 1.05),
        EndocanthionLeft => (0.97, 0.82),
        ExocanthionLeft => (2.15, 2.43),
        AlareRight => (1.04, 1.47),
        AlareLeft => (0.67, 0.97),
    };
    if split == "train" {
        train
    } else {
        test
    }
}

fn row(variation: &str, landmark: LandmarkName, split: &str, e: &[&LandmarkError]) -> AccuracyRow {
    let n = e.len();
    let mean = e.iter().map(|x| x.error_mm).sum::<f64>() / n as f64;
    let var = e
        .iter()
        .map(|x| (x.error_mm - mean) * (x.error_mm - mean))
        .sum::<f64>()
        / n as f64;
    let sided: Vec<bool> = e.iter().filter_map(|x| x.swapped).collect();
    AccuracyRow {
        variation: variation.into(),
        landmark,
        split: split.into(),
        n,
        mean,
        std: var.sqrt(),
        min: e.iter().map(|x| x.error_mm).fold(f64::INFINITY, f64::min),
        max: e.iter().map(|x| x.error_mm).fold(0.0, f64::max),
        within_10: e.iter().filter(|x| x.error_mm <= 10.0).count() as f64 / n as f64,
        within_20: e.iter().filter(|x| x.error_mm <= 20.0).count() as f64 / n as f64,
        swapped: (!sided.is_empty())
            .then(|| sided.iter().filter(|&&b| b).count() as f64 / sided.len() as f64),
    }
}

/// The variations of `names`, in table order: the stress benchmark's in
/// [`Variation::ALL`](crate::synth::stress::Variation::ALL) order, any
/// other name after them, alphabetically (the empty one first).
fn variation_order<'a>(names: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    use crate::synth::stress::Variation;
    let mut v: Vec<&str> = names.into_iter().collect();
    v.sort_by_key(|n| {
        (
            Variation::parse(n).map_or(usize::MAX, |x| x as usize),
            n.to_string(),
        )
    });
    v.dedup();
    v
}

/// One row per variation, landmark (in [`LandmarkName::ALL`] order) and
/// split (`train`, `test`, then `all`), for the landmarks with any error.
pub fn accuracy(errors: &[LandmarkError]) -> Vec<AccuracyRow> {
    let mut by: BTreeMap<(&str, LandmarkName, &str), Vec<&LandmarkError>> = BTreeMap::new();
    for e in errors.iter().filter(|e| e.error_mm.is_finite()) {
        let v = e.variation.as_str();
        by.entry((v, e.landmark, e.split.as_str()))
            .or_default()
            .push(e);
        by.entry((v, e.landmark, "all")).or_default().push(e);
    }
    let mut rows = Vec::new();
    for v in variation_order(errors.iter().map(|e| e.variation.as_str())) {
        for name in LandmarkName::ALL {
            for split in ["train", "test", "all"] {
                if let Some(e) = by.get(&(v, name, split)) {
                    rows.push(row(v, name, split, e));
                }
            }
        }
    }
    rows
}

/// The rows as a table: `variation` (null outside a stress benchmark),
/// `landmark, split, n, mean_mm, std_mm, min_mm, max_mm, within_10mm,
/// within_20mm, swapped` (null for a midline landmark) and `thesis_mean_mm`.
pub fn accuracy_table(rows: &[AccuracyRow]) -> Table {
    let f = |g: &dyn Fn(&AccuracyRow) -> f64| Column::F64(rows.iter().map(g).collect());
    Table::new()
        .col(
            "variation",
            Column::OptStr(
                rows.iter()
                    .map(|r| (!r.variation.is_empty()).then(|| r.variation.clone()))
                    .collect(),
            ),
        )
        .col(
            "landmark",
            Column::Str(rows.iter().map(|r| r.landmark.as_str().into()).collect()),
        )
        .col(
            "split",
            Column::Str(rows.iter().map(|r| r.split.clone()).collect()),
        )
        .col("n", Column::U32(rows.iter().map(|r| r.n as u32).collect()))
        .col("mean_mm", f(&|r| r.mean))
        .col("std_mm", f(&|r| r.std))
        .col("min_mm", f(&|r| r.min))
        .col("max_mm", f(&|r| r.max))
        .col("within_10mm", f(&|r| r.within_10))
        .col("within_20mm", f(&|r| r.within_20))
        .col(
            "swapped",
            Column::OptF64(rows.iter().map(|r| r.swapped).collect()),
        )
        .col("thesis_mean_mm", f(&|r| thesis_mean(r.landmark, &r.split)))
}

/// The rows as a Markdown table with the thesis's mean beside each; with
/// variations, a variation column first and the share of swapped sides
/// last.
pub fn accuracy_markdown(rows: &[AccuracyRow]) -> String {
    let varied = rows.iter().any(|r| !r.variation.is_empty());
    let mut s = String::new();
    if varied {
        s.push_str("| variation | landmark | split | faces | mean (mm) | std | min | max | ≤ 10 mm | ≤ 20 mm | thesis mean | swapped |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    } else {
        s.push_str("| landmark | split | faces | mean (mm) | std | min | max | ≤ 10 mm | ≤ 20 mm | thesis mean |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    }
    for r in rows {
        if varied {
            let _ = write!(s, "| {} ", r.variation);
        }
        let _ = write!(
            s,
            "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} % | {:.1} % | {:.2} |",
            r.landmark.as_str(),
            r.split,
            r.n,
            r.mean,
            r.std,
            r.min,
            r.max,
            100.0 * r.within_10,
            100.0 * r.within_20,
            thesis_mean(r.landmark, &r.split)
        );
        if varied {
            match r.swapped {
                Some(x) => {
                    let _ = write!(s, " {:.0} % |", 100.0 * x);
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s
}

/// One registered or rejected face of a stress benchmark, for
/// [`variation_summary`].
#[derive(Debug, Clone, PartialEq)]
pub struct FaceOutcome {
    /// Face id.
    pub face: String,
    /// Its variation.
    pub variation: String,
    /// Whether it was registered (not rejected).
    pub registered: bool,
    /// Its mean dense correspondence error against the truth (mm), when
    /// registered with a truth.
    pub correspondence_mm: Option<f64>,
}

/// The summary of one variation.
#[derive(Debug, Clone, PartialEq)]
pub struct VariationRow {
    /// The variation.
    pub variation: String,
    /// Faces.
    pub faces: usize,
    /// Faces registered.
    pub registered: usize,
    /// Faces with at least one sided landmark found on the wrong side.
    pub faces_swapped: usize,
    /// Mean landmark error over every landmark of every face (mm).
    pub landmark_mean_mm: f64,
    /// The largest landmark error (mm).
    pub landmark_max_mm: f64,
    /// The landmark with the largest mean error, and that mean (mm).
    pub worst: Option<(LandmarkName, f64)>,
    /// Share of landmark detections within 10 mm (0..1).
    pub within_10: f64,
    /// Mean over the registered faces of their mean correspondence error (mm).
    pub correspondence_mean_mm: Option<f64>,
    /// The largest of those per-face means (mm).
    pub correspondence_max_mm: Option<f64>,
}

/// One row per variation (in table order) of the faces and their
/// landmark errors.
pub fn variation_summary(errors: &[LandmarkError], faces: &[FaceOutcome]) -> Vec<VariationRow> {
    let names = variation_order(
        faces
            .iter()
            .map(|f| f.variation.as_str())
            .chain(errors.iter().map(|e| e.variation.as_str())),
    );
    let rows = accuracy(errors);
    names
        .into_iter()
        .map(|v| {
            let fs: Vec<&FaceOutcome> = faces.iter().filter(|f| f.variation == v).collect();
            let es: Vec<&LandmarkError> = errors
                .iter()
                .filter(|e| e.variation == v && e.error_mm.is_finite())
                .collect();
            let swapped: std::collections::BTreeSet<&str> = es
                .iter()
                .filter(|e| e.swapped == Some(true))
                .map(|e| e.face.as_str())
                .collect();
            let corr: Vec<f64> = fs.iter().filter_map(|f| f.correspondence_mm).collect();
            let n = es.len().max(1) as f64;
            VariationRow {
                variation: v.into(),
                faces: fs.len(),
                registered: fs.iter().filter(|f| f.registered).count(),
                faces_swapped: swapped.len(),
                landmark_mean_mm: es.iter().map(|e| e.error_mm).sum::<f64>() / n,
                landmark_max_mm: es.iter().map(|e| e.error_mm).fold(0.0, f64::max),
                worst: rows
                    .iter()
                    .filter(|r| r.variation == v && r.split == "all")
                    .max_by(|a, b| a.mean.total_cmp(&b.mean))
                    .map(|r| (r.landmark, r.mean)),
                within_10: es.iter().filter(|e| e.error_mm <= 10.0).count() as f64 / n,
                correspondence_mean_mm: (!corr.is_empty())
                    .then(|| corr.iter().sum::<f64>() / corr.len() as f64),
                correspondence_max_mm: corr.iter().copied().reduce(f64::max),
            }
        })
        .collect()
}

/// The variation summary as a table: `variation, faces, registered,
/// faces_swapped, landmark_mean_mm, landmark_max_mm, worst_landmark,
/// worst_landmark_mean_mm, within_10mm, correspondence_mean_mm,
/// correspondence_max_mm`.
pub fn variation_table(rows: &[VariationRow]) -> Table {
    let u = |g: &dyn Fn(&VariationRow) -> usize| {
        Column::U32(rows.iter().map(|r| g(r) as u32).collect())
    };
    let f = |g: &dyn Fn(&VariationRow) -> f64| Column::F64(rows.iter().map(g).collect());
    let o = |g: &dyn Fn(&VariationRow) -> Option<f64>| Column::OptF64(rows.iter().map(g).collect());
    Table::new()
        .col(
            "variation",
            Column::Str(rows.iter().map(|r| r.variation.clone()).collect()),
        )
        .col("faces", u(&|r| r.faces))
        .col("registered", u(&|r| r.registered))
        .col("faces_swapped", u(&|r| r.faces_swapped))
        .col("landmark_mean_mm", f(&|r| r.landmark_mean_mm))
        .col("landmark_max_mm", f(&|r| r.landmark_max_mm))
        .col(
            "worst_landmark",
            Column::OptStr(
                rows.iter()
                    .map(|r| r.worst.map(|w| w.0.as_str().to_string()))
                    .collect(),
            ),
        )
        .col("worst_landmark_mean_mm", o(&|r| r.worst.map(|w| w.1)))
        .col("within_10mm", f(&|r| r.within_10))
        .col("correspondence_mean_mm", o(&|r| r.correspondence_mean_mm))
        .col("correspondence_max_mm", o(&|r| r.correspondence_max_mm))
}

/// The stress benchmark in Markdown: the summary per variation, then each
/// landmark's mean (and largest) error per variation (split `all`).
pub fn stress_markdown(summary: &[VariationRow], rows: &[AccuracyRow]) -> String {
    let mm = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
    let mut s = String::from(
        "| variation | faces | registered | faces with a side swapped | landmarks: mean (mm) | max | ≤ 10 mm | worst landmark (mean) | correspondence: mean (mm) | worst face |\n|---|---:|---:|---:|---:|---:|---:|---|---:|---:|\n",
    );
    for r in summary {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {:.1} | {:.1} % | {} | {} | {} |",
            r.variation,
            r.faces,
            r.registered,
            r.faces_swapped,
            r.landmark_mean_mm,
            r.landmark_max_mm,
            100.0 * r.within_10,
            r.worst
                .map_or("-".into(), |(n, m)| format!("{} ({m:.2})", n.as_str())),
            mm(r.correspondence_mean_mm),
            mm(r.correspondence_max_mm),
        );
    }
    let variations: Vec<&str> = summary.iter().map(|r| r.variation.as_str()).collect();
    s.push_str(
        "\nMean error per landmark and variation, mm (in brackets the largest):\n\n| landmark |",
    );
    for v in &variations {
        let _ = write!(s, " {v} |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---:|".repeat(variations.len()));
    s.push('\n');
    for name in LandmarkName::ALL {
        let cells: Vec<Option<&AccuracyRow>> = variations
            .iter()
            .map(|v| {
                rows.iter()
                    .find(|r| r.variation == *v && r.landmark == name && r.split == "all")
            })
            .collect();
        if cells.iter().all(|c| c.is_none()) {
            continue;
        }
        let _ = write!(s, "| {} |", name.as_str());
        for c in cells {
            match c {
                Some(r) => {
                    let _ = write!(s, " {:.2} ({:.1}) |", r.mean, r.max);
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(face: &str, split: &str, l: LandmarkName, d: f64) -> LandmarkError {
        LandmarkError {
            face: face.into(),
            split: split.into(),
            variation: String::new(),
            landmark: l,
            error_mm: d,
            swapped: None,
        }
    }

    #[test]
    fn rows_have_the_exact_statistics() {
        use LandmarkName::*;
        let errs = vec![
            e("a", "train", Pronasal, 1.0),
            e("b", "train", Pronasal, 3.0),
            e("c", "test", Pronasal, 12.0),
            e("c", "test", Nasion, 25.0),
            e("d", "test", Nasion, f64::NAN),
        ];
        let rows = accuracy(&errs);
        let names: Vec<(LandmarkName, &str)> = rows
            .iter()
            .map(|r| (r.landmark, r.split.as_str()))
            .collect();
        assert_eq!(
            names,
            vec![
                (Nasion, "test"),
                (Nasion, "all"),
                (Pronasal, "train"),
                (Pronasal, "test"),
                (Pronasal, "all")
            ]
        );
        let train = &rows[2];
        assert_eq!((train.n, train.mean, train.std), (2, 2.0, 1.0));
        assert_eq!((train.min, train.max, train.within_10), (1.0, 3.0, 1.0));
        let all = &rows[4];
        assert_eq!(all.n, 3);
        assert!((all.within_10 - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(all.within_20, 1.0);
        assert_eq!((rows[0].within_10, rows[0].within_20), (0.0, 0.0));
        let md = accuracy_markdown(&rows);
        assert!(
            md.contains(
                "| pronasal | train | 2 | 2.00 | 1.00 | 1.00 | 3.00 | 100.0 % | 100.0 % | 2.46 |"
            ),
            "{md}"
        );
        assert_eq!(accuracy_table(&rows).batch().unwrap().num_rows(), 5);
    }
}
