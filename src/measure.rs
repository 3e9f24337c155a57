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
    over_scan(&closest_distances(points, scan, None), scan)
}

/// A point's closest surface point, as [`closest_distances`] finds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Its distance (mm).
    pub distance: f64,
    /// The triangle it lies on.
    pub triangle: u32,
}

/// The same points a step earlier, and their closest points.
pub type Earlier<'a> = (&'a [[f64; 3]], &'a [Closest]);

/// The closest point of every point. With `earlier`, the same points a
/// step earlier and their closest points (a point with none there is
/// searched without a bound), whose distances bound the new
/// ones (a point that moved by `m` is at most `m` farther from the surface
/// than before), so the search prunes more
/// ([`SurfaceIndex::closest_within`]); the answers are the same either way.
pub fn closest_distances(
    points: &[[f64; 3]],
    scan: &SurfaceIndex,
    earlier: Option<Earlier<'_>>,
) -> Vec<Closest> {
    let one = |i: usize, p: &[f64; 3]| {
        let h = match earlier.and_then(|(before, found)| Some((before.get(i)?, found.get(i)?))) {
            Some((q, c)) => scan.closest_within(*p, c.distance + mesh::dist(*p, *q)),
            None => scan.closest(*p),
        };
        Closest {
            distance: h.t,
            triangle: h.triangle,
        }
    };
    points
        .par_iter()
        .enumerate()
        .map(|(i, p)| one(i, p))
        .collect()
}

/// The distances of [`closest_distances`] whose closest point is not on a
/// border triangle (`None` where it is: the point is beyond the scan).
pub fn over_scan(found: &[Closest], scan: &SurfaceIndex) -> Vec<Option<f64>> {
    found
        .iter()
        .map(|c| (!scan.on_border(c.triangle)).then_some(c.distance))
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
    fn the_step_before_changes_no_distance() {
        // Points above a bumpy grid, moved a little between two steps;
        // one point of the earlier step missing.
        let scan = SurfaceIndex::new(&crate::geometry::spatial::tests::bumpy()).unwrap();
        let before: Vec<[f64; 3]> = (0..200)
            .map(|k| {
                let f = k as f64;
                [
                    (f * 0.41) % 21.0 - 1.0,
                    (f * 0.77) % 21.0 - 1.0,
                    (f * 0.2).sin() * 3.0,
                ]
            })
            .collect();
        let now: Vec<[f64; 3]> = before
            .iter()
            .enumerate()
            .map(|(k, p)| mesh::add(*p, [0.0, 0.1 * (k % 3) as f64, -0.3]))
            .collect();
        let found = closest_distances(&before, &scan, None);
        let plain = closest_distances(&now, &scan, None);
        assert_eq!(
            closest_distances(&now, &scan, Some((&before, &found))),
            plain
        );
        assert_eq!(
            closest_distances(&now, &scan, Some((&before[..150], &found[..150]))),
            plain
        );
        assert_eq!(
            over_scan(&plain, &scan),
            vertex_distances(&now, &scan),
            "the same distances as vertex_distances"
        );
    }
}
