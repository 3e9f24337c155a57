//! Measurements of a registration, all in millimetres.
//!
//! - [`surface_distances`]: from every registered vertex to the closest
//!   point of the scan surface (thesis 5.4.1, figure 5.4), over the
//!   vertices that lie over the scan: a vertex whose closest point is on a
//!   triangle touching the scan's boundary is beyond the scanned area (the
//!   reference usually covers more than a scan does) and is left out, since
//!   its distance measures the scan's extent, not the fit;
//! - their summary is a [`crate::stats::Stats`] (mean, lower median,
//!   nearest-rank 95th percentile, maximum; NaN for an empty sample);
//! - [`correspondence_errors`]: where a scan has dense ground truth, the
//!   distance between registered vertex i and the true position of the
//!   anatomical point that is reference vertex i, over the vertices whose
//!   true position the scan covers.

use crate::geometry::spatial::SurfaceIndex;
use crate::mesh;
use rayon::prelude::*;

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
