//! Measurements of a registration, all in millimetres.
//!
//! - [`surface_distances`]: from every registered vertex to the closest
//!   point of the scan surface (thesis 5.4.1, figure 5.4), over the
//!   vertices that lie over the scan: a vertex whose closest point is on a
//!   triangle touching the scan's boundary is beyond the scanned area (the
//!   reference usually covers more than a scan does) and is left out, since
//!   its distance measures the scan's extent, not the fit;
//! - [`Stats`]: mean, median, 95th percentile and maximum of a sample
//!   (an empty sample has `n = 0` and NaN statistics, never zeros: a
//!   registration that measured no vertex must not read as a perfect
//!   fit), and [`median`], the interpolated median of a sample;
//! - [`correspondence_errors`]: where a scan has dense ground truth, the
//!   distance between registered vertex i and the true position of the
//!   anatomical point that is reference vertex i, over the vertices whose
//!   true position the scan covers.

use crate::geometry::spatial::SurfaceIndex;
use crate::mesh;
use rayon::prelude::*;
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
    /// Median (lower middle for an even count).
    pub median: f64,
    /// 95th percentile (nearest rank).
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
        let rank = |q: f64| v[((q * n as f64).ceil() as usize).clamp(1, n) - 1];
        Stats {
            n: n as u32,
            mean: v.iter().sum::<f64>() / n as f64,
            median: v[(n - 1) / 2],
            p95: rank(0.95),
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

/// Closest-point distance to the indexed surface of every point that lies
/// over it (closest point not on a border triangle).
pub fn surface_distances(points: &[[f64; 3]], scan: &SurfaceIndex) -> Vec<f64> {
    vertex_distances(points, scan)
        .into_iter()
        .flatten()
        .collect()
}

/// Per point, the closest-point distance to the surface, or `None` when
/// the closest point lies on a border triangle (the point is beyond the scan).
pub fn vertex_distances(points: &[[f64; 3]], scan: &SurfaceIndex) -> Vec<Option<f64>> {
    points
        .par_iter()
        .map(|p| {
            let h = scan.closest(*p);
            (!scan.on_border(h.triangle)).then_some(h.t)
        })
        .collect()
}

/// The vertices whose true position lies within `cover_mm` of the scan
/// surface (the part of the reference the scan actually shows).
pub fn covered(truth: &[[f64; 3]], scan: &SurfaceIndex, cover_mm: f64) -> Vec<bool> {
    truth
        .par_iter()
        .map(|p| scan.closest(*p).t <= cover_mm)
        .collect()
}

/// |registered_i - truth_i| over the covered vertices.
pub fn correspondence_errors(
    registered: &[[f64; 3]],
    truth: &[[f64; 3]],
    covered: &[bool],
) -> Vec<f64> {
    registered
        .iter()
        .zip(truth)
        .zip(covered)
        .filter(|(_, c)| **c)
        .map(|((a, b), _)| mesh::dist(*a, *b))
        .collect()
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
}
