//! Small, deterministic binary classifiers for the landmark detector
//! (thesis 4.2.1, "Supervised learning", and table 4.1).
//!
//! [`Mlp`] is a multi-layer perceptron and [`AdaBoost`] boosts decision
//! stumps; [`Classifier`] holds either and is what models store. Both are
//! trained single-threaded from a seeded `ChaCha8Rng`, so the same data and
//! seed give bit-identical parameters. [`Standardiser`] scales features to
//! zero mean and unit deviation, [`balance`] oversamples the rarer class by
//! repetition and [`cross_validate`] reports per-class true-positive rates
//! over k folds, grouped by face when group ids are given. Class 0 is
//! "non-landmark" (`false`), class 1 "landmark" (`true`).

pub mod adaboost;
pub mod mlp;

pub use adaboost::{AdaBoost, AdaBoostParams};
pub use mlp::{Activation, Mlp, MlpParams};

use crate::error::{Error, Result};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A labelled sample set: `rows()` rows of `dim` features, row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Samples {
    /// Features per row.
    pub dim: usize,
    /// Row-major features, `len() = rows * dim`.
    pub x: Vec<f64>,
    /// Labels: `true` = class 1 (landmark).
    pub y: Vec<bool>,
}

impl Samples {
    /// An empty set of `dim` features per row.
    pub fn new(dim: usize) -> Self {
        Samples {
            dim,
            x: Vec::new(),
            y: Vec::new(),
        }
    }

    /// Appends one row (`row.len()` must be `dim`; checked by [`validate`](Self::validate)).
    pub fn push(&mut self, row: &[f64], label: bool) {
        self.x.extend_from_slice(row);
        self.y.push(label);
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.y.len()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }

    /// Rows of each class: `[class 0, class 1]`.
    pub fn class_counts(&self) -> [usize; 2] {
        let pos = self.y.iter().filter(|&&b| b).count();
        [self.y.len() - pos, pos]
    }

    /// The rows `idx`, in that order.
    pub fn subset(&self, idx: &[usize]) -> Samples {
        let mut s = Samples::new(self.dim);
        s.x.reserve(idx.len() * self.dim);
        for &i in idx {
            s.push(self.row(i), self.y[i]);
        }
        s
    }

    /// Checks the shape and that every feature is finite; `context` names
    /// the caller in the error.
    pub fn validate(&self, context: &str) -> Result<()> {
        if self.dim == 0 {
            return Err(Error::input(
                context,
                "samples have 0 features; give at least one feature per row",
            ));
        }
        if self.x.len() != self.y.len() * self.dim {
            return Err(Error::input(
                context,
                format!(
                    "{} feature values for {} labels of {} features each; every row needs exactly {} values",
                    self.x.len(),
                    self.y.len(),
                    self.dim,
                    self.dim
                ),
            ));
        }
        if let Some(i) = self.x.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                context,
                format!(
                    "feature {} of row {} is {}; features must be finite (drop or repair such vertices)",
                    i % self.dim,
                    i / self.dim,
                    self.x[i]
                ),
            ));
        }
        Ok(())
    }

    /// Checks [`validate`](Self::validate) and that both classes occur.
    pub fn validate_two_classes(&self, context: &str) -> Result<()> {
        self.validate(context)?;
        let [neg, pos] = self.class_counts();
        if neg == 0 || pos == 0 {
            return Err(Error::input(
                context,
                format!(
                    "training needs samples of both classes, found {neg} of class 0 and {pos} of class 1"
                ),
            ));
        }
        Ok(())
    }
}

/// Per-feature mean and standard deviation of training data; maps a row
/// to `(x - mean) / std`. A feature with zero (or non-finite) deviation
/// gets `std = 1`, so it is only centred.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Standardiser {
    /// Means, one per feature.
    pub mean: Vec<f64>,
    /// Population standard deviations (1 where the data are constant).
    pub std: Vec<f64>,
}

/// An error of a loaded classifier or of its statistics (read from a
/// landmark model file); the message starts with the field (`mlp.layers[0].w: …`).
pub(crate) fn bad_model(message: impl Into<String>) -> Error {
    Error::input("landmark model", message)
}

impl Standardiser {
    /// The statistics of `data` (population deviation, divisor `n`).
    pub fn fit(data: &Samples) -> Result<Standardiser> {
        data.validate("standardiser")?;
        let n = data.rows();
        if n == 0 {
            return Err(Error::input(
                "standardiser",
                "no rows to compute statistics from; give at least one sample",
            ));
        }
        let d = data.dim;
        let mut mean = vec![0.0; d];
        for i in 0..n {
            for (m, v) in mean.iter_mut().zip(data.row(i)) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let mut var = vec![0.0; d];
        for i in 0..n {
            for ((s, v), m) in var.iter_mut().zip(data.row(i)).zip(&mean) {
                *s += (v - m) * (v - m);
            }
        }
        let std = var
            .iter()
            .map(|s| {
                let sd = (s / n as f64).sqrt();
                if sd > 0.0 && sd.is_finite() {
                    sd
                } else {
                    1.0
                }
            })
            .collect();
        Ok(Standardiser { mean, std })
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Checks loaded statistics for `dim` features: finite means, finite
    /// positive deviations. The message starts with the field.
    pub fn check(&self, dim: usize) -> crate::Result<()> {
        for (name, v) in [("mean", &self.mean), ("std", &self.std)] {
            if v.len() != dim {
                return Err(bad_model(format!(
                    "{name}: {} values; the descriptor has {dim} entries",
                    v.len()
                )));
            }
        }
        if let Some(i) = self.mean.iter().position(|m| !m.is_finite()) {
            return Err(bad_model(format!(
                "mean[{i}]: {} is not finite",
                self.mean[i]
            )));
        }
        if let Some(i) = self.std.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(bad_model(format!(
                "std[{i}]: {}; deviations must be finite and > 0",
                self.std[i]
            )));
        }
        Ok(())
    }

    /// Standardises one row in place (extra values beyond `dim` untouched).
    pub fn apply_in_place(&self, row: &mut [f64]) {
        for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
            *v = (*v - m) / s;
        }
    }

    /// A standardised copy of `data`.
    pub fn apply(&self, data: &Samples) -> Samples {
        let mut out = data.clone();
        for row in out.x.chunks_exact_mut(data.dim.max(1)) {
            self.apply_in_place(row);
        }
        out
    }
}

/// `data` with the rarer class repeated until both classes have the same
/// count: every rare row `floor(major / minor)` times, then the first
/// `major mod minor` rare rows once more (thesis 4.2.1: "we oversampled
/// the positive class by repeating the shape descriptors"). A set missing
/// a class is returned unchanged.
pub fn balance(data: &Samples) -> Samples {
    let [neg, pos] = data.class_counts();
    if neg == 0 || pos == 0 || neg == pos {
        return data.clone();
    }
    let rare = pos < neg;
    let (minor, major) = if rare { (pos, neg) } else { (neg, pos) };
    let rare_rows: Vec<usize> = (0..data.rows()).filter(|&i| data.y[i] == rare).collect();
    let mut out = data.clone();
    for _ in 1..major / minor {
        for &i in &rare_rows {
            out.push(data.row(i), rare);
        }
    }
    for &i in rare_rows.iter().take(major % minor) {
        out.push(data.row(i), rare);
    }
    out
}

/// What to train: a classifier kind and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassifierSpec {
    /// A multi-layer perceptron.
    Mlp(MlpParams),
    /// AdaBoost over decision stumps.
    Adaboost(AdaBoostParams),
}

/// A trained classifier of either kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Classifier {
    /// A multi-layer perceptron.
    Mlp(Mlp),
    /// AdaBoost over decision stumps.
    Adaboost(AdaBoost),
    /// Perceptrons trained from different seeds (`MlpParams::ensemble`
    /// above 1); the probability is their mean.
    MlpEnsemble(Vec<Mlp>),
}

impl Classifier {
    /// Trains the classifier `spec` on `data` with randomness from `seed`.
    /// An MLP ensemble's member 0 is trained from `seed` itself, so it is
    /// the network a single MLP would be; member `j` from
    /// `mix_seed(seed, j)`.
    pub fn fit(spec: &ClassifierSpec, data: &Samples, seed: u64) -> Result<Classifier> {
        Ok(match spec {
            ClassifierSpec::Mlp(p) if p.ensemble > 1 => Classifier::MlpEnsemble(
                (0..p.ensemble)
                    .into_par_iter()
                    .map(|j| {
                        let s = if j == 0 {
                            seed
                        } else {
                            mix_seed(seed, j as u64)
                        };
                        Mlp::fit(data, p, s)
                    })
                    .collect::<Result<_>>()?,
            ),
            ClassifierSpec::Mlp(p) => Classifier::Mlp(Mlp::fit(data, p, seed)?),
            ClassifierSpec::Adaboost(p) => Classifier::Adaboost(AdaBoost::fit(data, p)?),
        })
    }

    /// The probability of class 1 for one row (see each kind for its meaning).
    pub fn predict_proba(&self, row: &[f64]) -> f64 {
        match self {
            Classifier::Mlp(m) => m.predict_proba(row),
            Classifier::Adaboost(a) => a.predict_proba(row),
            Classifier::MlpEnsemble(ms) => {
                ms.iter().map(|m| m.predict_proba(row)).sum::<f64>() / ms.len().max(1) as f64
            }
        }
    }

    /// The predicted class: `predict_proba(row) >= 0.5`.
    pub fn predict(&self, row: &[f64]) -> bool {
        self.predict_proba(row) >= 0.5
    }

    /// Checks a loaded classifier against what [`fit`](Self::fit) makes of
    /// `spec` on `dim` features (its kind, an ensemble's size, every
    /// member's shape and weights). The message starts with the field.
    pub fn check(&self, dim: usize, spec: &ClassifierSpec) -> crate::Result<()> {
        match (self, spec) {
            (Classifier::Mlp(m), ClassifierSpec::Mlp(p)) if p.ensemble == 1 => m
                .check(dim, &p.hidden)
                .map_err(|e| bad_model(format!("mlp.{}", e.into_message()))),
            (Classifier::MlpEnsemble(ms), ClassifierSpec::Mlp(p)) if p.ensemble > 1 => {
                if ms.len() != p.ensemble {
                    return Err(bad_model(format!(
                        "mlp_ensemble: {} networks; the settings say ensemble = {}",
                        ms.len(),
                        p.ensemble
                    )));
                }
                for (k, m) in ms.iter().enumerate() {
                    m.check(dim, &p.hidden).map_err(|e| {
                        bad_model(format!("mlp_ensemble[{k}].{}", e.into_message()))
                    })?;
                }
                Ok(())
            }
            (Classifier::Adaboost(a), ClassifierSpec::Adaboost(p)) => a
                .check(dim, p.rounds)
                .map_err(|e| bad_model(format!("adaboost.{}", e.into_message()))),
            (c, s) => Err(bad_model(format!(
                ": a {} classifier where the settings train {}",
                match c {
                    Classifier::Mlp(_) => "single MLP",
                    Classifier::MlpEnsemble(_) => "MLP ensemble",
                    Classifier::Adaboost(_) => "AdaBoost",
                },
                match s {
                    ClassifierSpec::Mlp(p) if p.ensemble > 1 => "an MLP ensemble",
                    ClassifierSpec::Mlp(_) => "a single MLP",
                    ClassifierSpec::Adaboost(_) => "AdaBoost",
                }
            ))),
        }
    }

    /// Number of features it expects.
    pub fn dim(&self) -> usize {
        match self {
            Classifier::Mlp(m) => m.dim(),
            Classifier::Adaboost(a) => a.dim(),
            Classifier::MlpEnsemble(ms) => ms.first().map_or(0, Mlp::dim),
        }
    }
}

/// How [`cross_validate`] prepares each training fold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CvOptions {
    /// Number of folds (at least 2).
    pub folds: usize,
    /// Seed of the fold assignment and of every fold's training.
    pub seed: u64,
    /// Fit a [`Standardiser`] on each training fold and apply it to both parts.
    pub standardise: bool,
    /// [`balance`] each training fold (the held-out fold is never changed).
    pub balance: bool,
}

impl Default for CvOptions {
    fn default() -> Self {
        CvOptions {
            folds: 10,
            seed: 0,
            standardise: true,
            balance: true,
        }
    }
}

/// Cross-validation result, pooled over folds: `tpr[c]` is the fraction
/// of held-out rows of class `c` predicted as `c` (class 0 = non-landmark,
/// class 1 = landmark), as in thesis table 4.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvReport {
    /// Folds used.
    pub folds: usize,
    /// Held-out rows of each class (over all folds).
    pub counts: [usize; 2],
    /// Correctly predicted held-out rows of each class.
    pub correct: [usize; 2],
    /// True-positive rate of each class, `correct / counts`.
    pub tpr: [f64; 2],
    /// Mean of the two rates.
    pub average: f64,
}

/// k-fold cross-validation of `spec` on `data`.
///
/// With `groups` (one id per row, e.g. the face a sample comes from) all
/// rows of a group fall in the same fold: the distinct ids are shuffled
/// with the seed and dealt to the folds in turn, so a face's samples never
/// sit on both sides. Without groups, each class is shuffled and dealt
/// separately (stratified folds). Folds are trained in parallel and
/// reduced in fold order, so the result does not depend on the thread
/// count. Fails when there are fewer groups (or rows of a class) than
/// folds, or a training fold lacks a class.
pub fn cross_validate(
    spec: &ClassifierSpec,
    data: &Samples,
    groups: Option<&[u32]>,
    opts: &CvOptions,
) -> Result<CvReport> {
    let ctx = "cross-validation";
    data.validate_two_classes(ctx)?;
    let k = opts.folds;
    if k < 2 {
        return Err(Error::setting(ctx, format!("{k} folds; use at least 2")));
    }
    let fold = fold_of_rows(data, groups, k, opts.seed)?;
    let results: Vec<Result<([usize; 2], [usize; 2])>> = (0..k)
        .into_par_iter()
        .map(|f| {
            let train_idx: Vec<usize> = (0..data.rows()).filter(|&i| fold[i] != f).collect();
            let test_idx: Vec<usize> = (0..data.rows()).filter(|&i| fold[i] == f).collect();
            let mut train = data.subset(&train_idx);
            let mut test = data.subset(&test_idx);
            if opts.standardise {
                let st = Standardiser::fit(&train)?;
                train = st.apply(&train);
                test = st.apply(&test);
            }
            if opts.balance {
                train = balance(&train);
            }
            train
                .validate_two_classes(&format!("cross-validation fold {f}"))
                .map_err(|e| {
                    Error::input(
                        ctx,
                        format!("{e}; use fewer folds or more data of the rare class"),
                    )
                })?;
            let clf = Classifier::fit(spec, &train, fold_seed(opts.seed, f))?;
            let mut counts = [0usize; 2];
            let mut correct = [0usize; 2];
            for i in 0..test.rows() {
                let c = test.y[i] as usize;
                counts[c] += 1;
                if clf.predict(test.row(i)) == test.y[i] {
                    correct[c] += 1;
                }
            }
            Ok((counts, correct))
        })
        .collect();
    let mut counts = [0usize; 2];
    let mut correct = [0usize; 2];
    for r in results {
        let (n, c) = r?;
        for j in 0..2 {
            counts[j] += n[j];
            correct[j] += c[j];
        }
    }
    let tpr = [0, 1].map(|j| correct[j] as f64 / counts[j].max(1) as f64);
    Ok(CvReport {
        folds: k,
        counts,
        correct,
        tpr,
        average: (tpr[0] + tpr[1]) / 2.0,
    })
}

/// The fold of every row (see [`cross_validate`]).
fn fold_of_rows(data: &Samples, groups: Option<&[u32]>, k: usize, seed: u64) -> Result<Vec<usize>> {
    let ctx = "cross-validation";
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = data.rows();
    let mut fold = vec![0usize; n];
    match groups {
        Some(g) => {
            if g.len() != n {
                return Err(Error::input(
                    ctx,
                    format!(
                        "{} group ids for {n} rows; give one group id per row",
                        g.len()
                    ),
                ));
            }
            let mut ids: Vec<u32> = g.to_vec();
            ids.sort_unstable();
            ids.dedup();
            if ids.len() < k {
                return Err(Error::input(
                    ctx,
                    format!(
                        "{} groups for {k} folds; use at most as many folds as groups (faces)",
                        ids.len()
                    ),
                ));
            }
            ids.shuffle(&mut rng);
            let mut by_id = std::collections::HashMap::with_capacity(ids.len());
            for (j, id) in ids.iter().enumerate() {
                by_id.insert(*id, j % k);
            }
            for (f, id) in fold.iter_mut().zip(g) {
                *f = by_id[id];
            }
        }
        None => {
            for class in [false, true] {
                let mut rows: Vec<usize> = (0..n).filter(|&i| data.y[i] == class).collect();
                if rows.len() < k {
                    return Err(Error::input(
                        ctx,
                        format!(
                            "{} rows of class {} for {k} folds; use at most as many folds as rows of each class",
                            rows.len(),
                            class as u8
                        ),
                    ));
                }
                rows.shuffle(&mut rng);
                for (j, &i) in rows.iter().enumerate() {
                    fold[i] = j % k;
                }
            }
        }
    }
    Ok(fold)
}

/// The training seed of fold `f`.
fn fold_seed(seed: u64, f: usize) -> u64 {
    mix_seed(seed, 0xC0FF_EE00 + f as u64)
}

/// A seed derived from `seed` and `stream` (SplitMix64 finaliser), for
/// independent but reproducible random streams.
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
