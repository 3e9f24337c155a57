//! Landmark accuracy: detected against ground-truth landmarks, per landmark
//! and split, as in the thesis's tables 3.1 and 4.2.
//!
//! [`accuracy`] reduces per-face errors to one row per landmark and split
//! (and an `all` split): count, mean, standard deviation, min and max in mm
//! and the shares within 10 and 20 mm. [`accuracy_table`] lays the rows out
//! for Parquet; [`accuracy_markdown`] writes them as a Markdown table next
//! to the thesis's own means, so a reader sees at once where this
//! implementation stands.

use super::LandmarkName;
use crate::corpus::tables::{Column, Table};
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
    /// The landmark.
    pub landmark: LandmarkName,
    /// Distance in mm.
    pub error_mm: f64,
}

/// Accuracy of one landmark over the faces of one split.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyRow {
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

fn row(landmark: LandmarkName, split: &str, e: &[f64]) -> AccuracyRow {
    let n = e.len();
    let mean = e.iter().sum::<f64>() / n as f64;
    let var = e.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    AccuracyRow {
        landmark,
        split: split.into(),
        n,
        mean,
        std: var.sqrt(),
        min: e.iter().copied().fold(f64::INFINITY, f64::min),
        max: e.iter().copied().fold(0.0, f64::max),
        within_10: e.iter().filter(|&&x| x <= 10.0).count() as f64 / n as f64,
        within_20: e.iter().filter(|&&x| x <= 20.0).count() as f64 / n as f64,
    }
}

/// One row per landmark (in [`LandmarkName::ALL`] order) and split
/// (`train`, `test`, then `all`), for the landmarks with any error.
pub fn accuracy(errors: &[LandmarkError]) -> Vec<AccuracyRow> {
    let mut by: BTreeMap<(LandmarkName, &str), Vec<f64>> = BTreeMap::new();
    for e in errors.iter().filter(|e| e.error_mm.is_finite()) {
        by.entry((e.landmark, e.split.as_str()))
            .or_default()
            .push(e.error_mm);
        by.entry((e.landmark, "all")).or_default().push(e.error_mm);
    }
    let mut rows = Vec::new();
    for name in LandmarkName::ALL {
        for split in ["train", "test", "all"] {
            if let Some(e) = by.get(&(name, split)) {
                rows.push(row(name, split, e));
            }
        }
    }
    rows
}

/// The rows as a table: `landmark, split, n, mean_mm, std_mm, min_mm,
/// max_mm, within_10mm, within_20mm, thesis_mean_mm`.
pub fn accuracy_table(rows: &[AccuracyRow]) -> Table {
    let f = |g: &dyn Fn(&AccuracyRow) -> f64| Column::F64(rows.iter().map(g).collect());
    Table::new()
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
        .col("thesis_mean_mm", f(&|r| thesis_mean(r.landmark, &r.split)))
}

/// The rows as a Markdown table with the thesis's mean beside each.
pub fn accuracy_markdown(rows: &[AccuracyRow]) -> String {
    let mut s = String::from(
        "| landmark | split | faces | mean (mm) | std | min | max | ≤ 10 mm | ≤ 20 mm | thesis mean |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let _ = writeln!(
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
            landmark: l,
            error_mm: d,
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
