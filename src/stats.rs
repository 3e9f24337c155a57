//! Sample statistics, each estimator named once. The crate uses five
//! definitions of a median or quantile, kept apart because each feeds
//! outputs that must stay byte-identical between versions:
//!
//! | function | definition | used for |
//! |---|---|---|
//! | [`median`] | mean of the two middle values for an even count | spike removal's local medians, the trained detector's recentring |
//! | [`upper_median`] | the upper middle value | the face check's median edge length |
//! | [`lower_median_sorted`] | the lower middle value | [`Stats::median`] of every distance sample (tables, reports) |
//! | [`nearest_rank_sorted`] | the nearest-rank quantile, `v[ceil(q n) - 1]` | [`Stats::p95`] |
//! | [`quantile_sorted`] | linear interpolation between order statistics ("type 7") | the data card's and figures' [`Summary`] and [`BoxStats`] |
//!
//! [`Stats`] summarises a registration's distances (an empty sample has
//! `n = 0` and NaN statistics, never zeros: a registration that measured
//! no vertex must not read as a perfect fit). This module imports nothing
//! of the crate.

use serde::{Deserialize, Serialize};

/// Summary statistics of a sample (mm). The statistics of an empty sample
/// are NaN (serialised to JSON as `null`, written to tables as null), so
/// that "nothing was measured" never reads as a distance of 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Number of values.
    pub n: u32,
    /// Mean.
    pub mean: f64,
    /// Median (lower middle for an even count, [`lower_median_sorted`]).
    pub median: f64,
    /// 95th percentile (nearest rank, [`nearest_rank_sorted`]).
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

impl Default for Stats {
    /// The statistics of an empty sample ([`Stats::EMPTY`]).
    fn default() -> Self {
        Stats::EMPTY
    }
}

impl std::fmt::Display for Stats {
    /// `mean 0.096 mm, p95 0.392 mm over 2508 values`, or `nothing
    /// measured (0 values)` for an empty sample.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_empty() {
            write!(f, "nothing measured (0 values)")
        } else {
            write!(
                f,
                "mean {:.3} mm, p95 {:.3} mm over {} values",
                self.mean, self.p95, self.n
            )
        }
    }
}

impl Stats {
    /// The statistics of an empty sample: `n = 0`, every statistic NaN.
    pub const EMPTY: Stats = Stats {
        n: 0,
        mean: f64::NAN,
        median: f64::NAN,
        p95: f64::NAN,
        max: f64::NAN,
    };

    /// True when no value was measured.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `f(self)` when something was measured, else `None` (a table's null).
    pub fn get(&self, f: impl Fn(&Stats) -> f64) -> Option<f64> {
        (!self.is_empty()).then(|| f(self))
    }

    /// Statistics of `values` ([`Stats::EMPTY`] for an empty sample).
    pub fn of(values: &[f64]) -> Stats {
        if values.is_empty() {
            return Stats::EMPTY;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        Stats {
            n: n as u32,
            mean: v.iter().sum::<f64>() / n as f64,
            median: lower_median_sorted(&v),
            p95: nearest_rank_sorted(&v, 0.95),
            max: v[n - 1],
        }
    }
}

/// The median of `x` (mean of the middle two for an even count); `x` is
/// reordered. `x` must not be empty.
pub fn median(x: &mut [f64]) -> f64 {
    x.sort_by(f64::total_cmp);
    let m = x.len() / 2;
    if x.len() % 2 == 1 {
        x[m]
    } else {
        0.5 * (x[m - 1] + x[m])
    }
}

/// The upper middle value of `x` (the element of rank `len / 2`, found
/// by selection, not a full sort); `x` is reordered. `x` must not be empty.
pub fn upper_median(x: &mut [f64]) -> f64 {
    let k = x.len() / 2;
    *x.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The lower middle value of sorted, non-empty `v`.
pub fn lower_median_sorted(v: &[f64]) -> f64 {
    v[(v.len() - 1) / 2]
}

/// The nearest-rank `q`-quantile of sorted, non-empty `v`:
/// `v[ceil(q n) - 1]`, clamped to the sample.
pub fn nearest_rank_sorted(v: &[f64], q: f64) -> f64 {
    let n = v.len();
    v[((q * n as f64).ceil() as usize).clamp(1, n) - 1]
}

/// A summary of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one value).
    pub sd: f64,
    /// Smallest value.
    pub min: f64,
    /// Median ([`quantile_sorted`] at 0.5).
    pub median: f64,
    /// 95th percentile ([`quantile_sorted`] at 0.95).
    pub p95: f64,
    /// Largest value.
    pub max: f64,
}

/// The `q`-quantile (`q` in [0, 1]) of sorted `v`; NaN when empty.
pub fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let h = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let i = h.floor() as usize;
    let j = (i + 1).min(v.len() - 1);
    v[i] + (h - i as f64) * (v[j] - v[i])
}

/// The finite values of `v`, sorted.
pub fn sorted(v: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut s: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    s
}

/// Summarises the finite values of `v`; `None` when there are none.
pub fn summary(v: impl IntoIterator<Item = f64>) -> Option<Summary> {
    let s = sorted(v);
    if s.is_empty() {
        return None;
    }
    let n = s.len();
    let mean = s.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        s.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    Some(Summary {
        n,
        mean,
        sd: var.sqrt(),
        min: s[0],
        median: quantile_sorted(&s, 0.5),
        p95: quantile_sorted(&s, 0.95),
        max: s[n - 1],
    })
}

/// The share of the finite values of `v` that are at most `limit`.
pub fn share_within(v: &[f64], limit: f64) -> f64 {
    let finite: Vec<&f64> = v.iter().filter(|x| x.is_finite()).collect();
    if finite.is_empty() {
        return f64::NAN;
    }
    finite.iter().filter(|x| ***x <= limit).count() as f64 / finite.len() as f64
}

/// Box-plot statistics: quartiles, whiskers at the most extreme values
/// within 1.5 interquartile ranges of the box, and the values beyond.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    /// Sample size.
    pub n: usize,
    /// Lower whisker.
    pub lo: f64,
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
    /// Upper whisker.
    pub hi: f64,
    /// Values beyond the whiskers.
    pub outliers: Vec<f64>,
}

impl BoxStats {
    /// The box of the finite values of `v`; `None` when there are none.
    pub fn of(v: impl IntoIterator<Item = f64>) -> Option<BoxStats> {
        let s = sorted(v);
        if s.is_empty() {
            return None;
        }
        let q1 = quantile_sorted(&s, 0.25);
        let q3 = quantile_sorted(&s, 0.75);
        let iqr = q3 - q1;
        let (fence_lo, fence_hi) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let lo = s.iter().copied().find(|x| *x >= fence_lo).unwrap_or(q1);
        let hi = s
            .iter()
            .rev()
            .copied()
            .find(|x| *x <= fence_hi)
            .unwrap_or(q3);
        Some(BoxStats {
            n: s.len(),
            lo,
            q1,
            median: quantile_sorted(&s, 0.5),
            q3,
            hi,
            outliers: s
                .iter()
                .copied()
                .filter(|x| *x < fence_lo || *x > fence_hi)
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut [7.0]), 7.0);
    }

    #[test]
    fn stats_of_a_known_sample() {
        let v: Vec<f64> = (1..=100).map(|i| i as f64).collect();
        let s = Stats::of(&v);
        assert_eq!(s.n, 100);
        assert_eq!(s.mean, 50.5);
        assert_eq!(s.median, 50.0);
        assert_eq!(s.p95, 95.0);
        assert_eq!(s.max, 100.0);
    }

    #[test]
    fn stats_of_nothing_are_not_zeros() {
        let e = Stats::of(&[]);
        assert_eq!(e.n, 0);
        assert!(e.is_empty());
        for v in [e.mean, e.median, e.p95, e.max] {
            assert!(v.is_nan(), "an empty sample gave {v}, not NaN");
        }
        assert_eq!(e.get(|s| s.mean), None);
        assert_eq!(Stats::of(&[2.0]).get(|s| s.mean), Some(2.0));
        assert_eq!(e.to_string(), "nothing measured (0 values)");
        assert!(!Stats::of(&[0.5]).to_string().contains("nothing"));
        // JSON (the --report) says null, not 0.
        let j = serde_json::to_value(e).unwrap();
        assert!(j["mean"].is_null(), "{j}");
    }

    #[test]
    fn quantiles_interpolate_and_summaries_ignore_nan() {
        let s = summary([4.0, 1.0, f64::NAN, 3.0, 2.0]).unwrap();
        assert_eq!((s.n, s.min, s.max, s.median), (4, 1.0, 4.0, 2.5));
        assert!((s.mean - 2.5).abs() < 1e-12);
        assert!((s.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.p95 - 3.85).abs() < 1e-12);
        assert!(summary([f64::NAN]).is_none());
        assert_eq!(share_within(&[1.0, 2.0, 3.0, 10.0], 2.0), 0.5);
    }

    #[test]
    fn box_whiskers_stop_at_the_fences() {
        let b = BoxStats::of((1..=9).map(f64::from).chain([100.0])).unwrap();
        assert_eq!(b.outliers, vec![100.0]);
        assert_eq!(b.hi, 9.0);
        assert_eq!(b.lo, 1.0);
        assert_eq!(b.median, 5.5);
    }

    #[test]
    fn the_five_medians_differ_as_documented() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(median(&mut v.clone()), 2.5);
        assert_eq!(upper_median(&mut [4.0, 1.0, 3.0, 2.0]), 3.0);
        assert_eq!(upper_median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(lower_median_sorted(&v), 2.0);
        assert_eq!(nearest_rank_sorted(&v, 0.5), 2.0);
        assert_eq!(quantile_sorted(&v, 0.5), 2.5);
        assert_eq!(nearest_rank_sorted(&v, 0.95), 4.0);
        assert_eq!(nearest_rank_sorted(&v, 0.0), 1.0);
        assert!((quantile_sorted(&v, 0.95) - 3.85).abs() < 1e-12);
    }
}
