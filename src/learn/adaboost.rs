//! Discrete AdaBoost over decision stumps (binary SAMME).
//!
//! Each round picks the stump (feature, threshold, polarity) with the
//! smallest weighted error `e`, gives it the vote `alpha = ½ ln((1-e)/e)`
//! and re-weights the rows by `exp(-alpha y h(x))`. Boosting stops early
//! when a stump is exact (its `e` is clamped to 1e-10, vote about 11.5) or
//! none beats chance. The search is exhaustive and tie-broken by feature
//! then threshold order, so training is deterministic without a seed.

use super::{bad_model, Samples};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// AdaBoost settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaBoostParams {
    /// Most boosting rounds (stumps).
    pub rounds: usize,
}

impl Default for AdaBoostParams {
    fn default() -> Self {
        AdaBoostParams { rounds: 100 }
    }
}

impl AdaBoostParams {
    /// Checks the settings; the message names the field and the range.
    pub fn validate(&self) -> Result<()> {
        crate::limits::count(
            "adaboost.rounds",
            self.rounds as u64,
            1,
            crate::limits::ADABOOST_ROUNDS,
        )
        .map_err(|e| Error::setting("adaboost parameters", e.into_message()))
    }
}

/// One decision stump: votes `polarity` when `x[feature] > threshold`,
/// `-polarity` otherwise, with weight `alpha`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stump {
    /// Feature index.
    pub feature: usize,
    /// Threshold (midway between two training values).
    pub threshold: f64,
    /// +1 or -1.
    pub polarity: f64,
    /// Vote weight.
    pub alpha: f64,
}

impl Stump {
    fn vote(&self, row: &[f64]) -> f64 {
        let above = row.get(self.feature).is_some_and(|&v| v > self.threshold);
        if above {
            self.polarity
        } else {
            -self.polarity
        }
    }
}

/// A boosted ensemble of stumps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaBoost {
    /// Number of input features.
    pub dim: usize,
    /// The stumps, in boosting order.
    pub stumps: Vec<Stump>,
}

/// Smallest weighted error used for a vote (an exact stump).
const MIN_ERROR: f64 = 1e-10;

impl AdaBoost {
    /// Trains on `data` (both classes required, features finite).
    pub fn fit(data: &Samples, params: &AdaBoostParams) -> Result<AdaBoost> {
        data.validate_two_classes("adaboost training")?;
        params.validate()?;
        let n = data.rows();
        if u32::try_from(n).is_err() {
            return Err(Error::input(
                "adaboost training",
                format!("{n} rows; at most {} fit the row index", u32::MAX),
            ));
        }
        let d = data.dim;
        let y: Vec<f64> = data.y.iter().map(|&b| if b { 1.0 } else { -1.0 }).collect();
        let columns = Columns::new(data, &y);
        let mut w = vec![1.0 / n as f64; n];
        let mut stumps = Vec::new();
        for _ in 0..params.rounds {
            let Some((feature, threshold, polarity, err)) = best_stump(&columns, &y, &w) else {
                break;
            };
            if err >= 0.5 - 1e-12 {
                break;
            }
            let e = err.max(MIN_ERROR);
            let alpha = 0.5 * ((1.0 - e) / e).ln();
            let stump = Stump {
                feature,
                threshold,
                polarity,
                alpha,
            };
            let mut total = 0.0;
            for i in 0..n {
                w[i] *= (-alpha * y[i] * stump.vote(data.row(i))).exp();
                total += w[i];
            }
            stumps.push(stump);
            if err <= MIN_ERROR || !(total > 0.0 && total.is_finite()) {
                break;
            }
            w.iter_mut().for_each(|v| *v /= total);
        }
        Ok(AdaBoost { dim: d, stumps })
    }

    /// Number of input features.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Checks a loaded ensemble against `dim` features and at most
    /// `rounds` stumps: every stump reads a feature below `dim`, has a
    /// finite threshold, a polarity of +1 or -1 and a finite vote of at
    /// least 0. The message starts with the field (`stumps[3].feature`).
    pub fn check(&self, dim: usize, rounds: usize) -> crate::Result<()> {
        if self.dim != dim {
            return Err(bad_model(format!(
                "dim: {}; the descriptor has {dim} entries",
                self.dim
            )));
        }
        if self.stumps.len() > rounds {
            return Err(bad_model(format!(
                "stumps: {}; training makes at most rounds = {rounds}",
                self.stumps.len()
            )));
        }
        for (k, st) in self.stumps.iter().enumerate() {
            if st.feature >= dim {
                return Err(bad_model(format!(
                    "stumps[{k}].feature: {}; the descriptor's entries are 0 to {}",
                    st.feature,
                    dim.saturating_sub(1)
                )));
            }
            if !st.threshold.is_finite() {
                return Err(bad_model(format!(
                    "stumps[{k}].threshold: {}; must be finite",
                    st.threshold
                )));
            }
            if st.polarity != 1.0 && st.polarity != -1.0 {
                return Err(bad_model(format!(
                    "stumps[{k}].polarity: {}; must be 1 or -1",
                    st.polarity
                )));
            }
            if !(st.alpha.is_finite() && st.alpha >= 0.0) {
                return Err(bad_model(format!(
                    "stumps[{k}].alpha: {}; must be finite and >= 0",
                    st.alpha
                )));
            }
        }
        Ok(())
    }

    /// The weighted vote `F(x) = sum alpha_t h_t(x)`.
    pub fn margin(&self, row: &[f64]) -> f64 {
        self.stumps.iter().map(|s| s.alpha * s.vote(row)).sum()
    }

    /// `1 / (1 + exp(-2 F(x)))`: AdaBoost's margin estimates half the
    /// log-odds (Friedman, Hastie and Tibshirani 2000), so this is its
    /// estimate of P(class 1); 0.5 for an ensemble without stumps.
    pub fn predict_proba(&self, row: &[f64]) -> f64 {
        let z = 2.0 * self.margin(row);
        if z >= 0.0 {
            1.0 / (1.0 + (-z).exp())
        } else {
            let e = z.exp();
            e / (1.0 + e)
        }
    }
}

/// The training rows sorted by each feature, once, with the values and
/// labels copied into that order so that the stump search reads them in
/// sequence (only the weights are gathered).
struct Columns {
    /// Per feature, row indices in ascending order of the value (ties by row).
    order: Vec<Vec<u32>>,
    /// Per feature, the values in that order.
    values: Vec<Vec<f64>>,
    /// Per feature, whether each row in that order is a positive.
    positive: Vec<Vec<bool>>,
}

impl Columns {
    fn new(data: &Samples, y: &[f64]) -> Self {
        let (n, d) = (data.rows(), data.dim);
        let mut order = Vec::with_capacity(d);
        let mut values = Vec::with_capacity(d);
        let mut positive = Vec::with_capacity(d);
        for f in 0..d {
            let mut idx: Vec<u32> = (0..n as u32).collect();
            idx.sort_by(|&a, &b| {
                data.x[a as usize * d + f]
                    .total_cmp(&data.x[b as usize * d + f])
                    .then(a.cmp(&b))
            });
            values.push(idx.iter().map(|&i| data.x[i as usize * d + f]).collect());
            positive.push(idx.iter().map(|&i| y[i as usize] > 0.0).collect());
            order.push(idx);
        }
        Columns {
            order,
            values,
            positive,
        }
    }
}

/// The stump with the smallest weighted error: (feature, threshold,
/// polarity, error), or `None` when there are no rows.
fn best_stump(columns: &Columns, y: &[f64], w: &[f64]) -> Option<(usize, f64, f64, f64)> {
    let total_pos: f64 = (0..y.len()).filter(|&i| y[i] > 0.0).map(|i| w[i]).sum();
    let total_neg: f64 = (0..y.len()).filter(|&i| y[i] < 0.0).map(|i| w[i]).sum();
    let mut best: Option<(usize, f64, f64, f64)> = None;
    let mut consider = |f: usize, thr: f64, err_plus: f64| {
        // Polarity +1 predicts class 1 above the threshold; -1 below.
        for (pol, err) in [(1.0, err_plus), (-1.0, total_pos + total_neg - err_plus)] {
            if best.is_none_or(|b| err < b.3) {
                best = Some((f, thr, pol, err));
            }
        }
    };
    for (f, ((idx, vals), pos)) in columns
        .order
        .iter()
        .zip(&columns.values)
        .zip(&columns.positive)
        .enumerate()
    {
        let first = *vals.first()?;
        // Everything above: polarity +1 errs on every negative.
        consider(f, first - 1.0, total_neg);
        let (mut left_pos, mut left_neg) = (0.0, 0.0);
        for j in 0..idx.len() {
            let wi = w[idx[j] as usize];
            if pos[j] {
                left_pos += wi;
            } else {
                left_neg += wi;
            }
            let v = vals[j];
            let Some(&vn) = vals.get(j + 1) else { break };
            if vn > v {
                consider(f, 0.5 * (v + vn), left_pos + (total_neg - left_neg));
            }
        }
    }
    best
}
