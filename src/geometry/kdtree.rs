//! A static k-d tree over 3D points: the nearest point within a radius.
//!
//! The pose search ([`crate::landmarks::pose`]) pairs about a thousand
//! template points with a scan's vertices at every step of a rigid ICP,
//! tens of thousands of queries per face. The bounding-volume hierarchy of
//! [`super::spatial`] answers closest-point-on-surface queries, several
//! times dearer than a nearest-vertex query, which is all a coarse pose
//! needs. The tree is a balanced median split on the widest axis, stored
//! implicitly in one permutation of the point indices (no nodes), so
//! building it is one sort-like pass and the result is a deterministic
//! function of the points. Written by hand: the k-d tree crates
//! (`kiddo` pulls in 17 crates) cost more compile time than these lines.

/// A k-d tree over a fixed set of points.
pub struct PointTree {
    points: Vec<[f64; 3]>,
    /// The point indices, in tree order: the node of range `lo..hi` is
    /// `order[(lo + hi) / 2]`, split on `axis[(lo + hi) / 2]`.
    order: Vec<u32>,
    axis: Vec<u8>,
}

impl PointTree {
    /// Builds the tree over `points` (non-finite points are left out).
    pub fn new(points: &[[f64; 3]]) -> Self {
        let mut order: Vec<u32> = (0..points.len() as u32)
            .filter(|&i| points[i as usize].iter().all(|c| c.is_finite()))
            .collect();
        let mut axis = vec![0u8; order.len()];
        build(points, &mut order, &mut axis);
        PointTree {
            points: points.to_vec(),
            order,
            axis,
        }
    }

    /// Number of points held.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// The index of the point nearest `q` and its squared distance, among
    /// the points closer than `max_dist`; ties go to the lower index.
    /// None when no point is that close.
    pub fn nearest(&self, q: [f64; 3], max_dist: f64) -> Option<(usize, f64)> {
        let mut best = (u32::MAX, max_dist * max_dist);
        self.search(0, self.order.len(), q, [0.0; 3], 0.0, &mut best);
        (best.0 != u32::MAX).then_some((best.0 as usize, best.1))
    }

    /// Searches range `lo..hi`, whose cell lies `off[k]` from `q` along
    /// each axis (`rd` the squared distance to the cell: Arya and Mount's
    /// incremental distance, so a query off the point sheet prunes on
    /// every axis, not only the current split's).
    fn search(
        &self,
        lo: usize,
        hi: usize,
        q: [f64; 3],
        mut off: [f64; 3],
        rd: f64,
        best: &mut (u32, f64),
    ) {
        if lo >= hi || rd > best.1 {
            return;
        }
        let mid = (lo + hi) / 2;
        let i = self.order[mid];
        let p = self.points[i as usize];
        let d2 = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
        if d2 < best.1 || (d2 == best.1 && best.0 != u32::MAX && i < best.0) {
            *best = (i, d2);
        }
        let a = self.axis[mid] as usize;
        let diff = q[a] - p[a];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(near.0, near.1, q, off, rd, best);
        let far_rd = rd - off[a] * off[a] + diff * diff;
        if far_rd <= best.1 {
            off[a] = diff;
            self.search(far.0, far.1, q, off, far_rd, best);
        }
    }
}

/// Arranges `order` (and fills `axis`) so that each range's middle element
/// is the median of the range along its widest axis.
fn build(points: &[[f64; 3]], order: &mut [u32], axis: &mut [u8]) {
    if order.len() <= 1 {
        return;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in order.iter() {
        let p = points[i as usize];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let a = (0..3)
        .max_by(|&x, &y| (hi[x] - lo[x]).total_cmp(&(hi[y] - lo[y])).then(y.cmp(&x)))
        .unwrap_or(0);
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&x, &y| {
        points[x as usize][a]
            .total_cmp(&points[y as usize][a])
            .then(x.cmp(&y))
    });
    axis[mid] = a as u8;
    let (left, right) = order.split_at_mut(mid);
    let (al, ar) = axis.split_at_mut(mid);
    build(points, left, al);
    build(points, &mut right[1..], &mut ar[1..]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(points: &[[f64; 3]], q: [f64; 3], max: f64) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for (i, p) in points.iter().enumerate() {
            let d2 = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
            if d2 < max * max && best.is_none_or(|b| d2 < b.1) {
                best = Some((i, d2));
            }
        }
        best
    }

    #[test]
    fn nearest_agrees_with_a_brute_force_search() {
        // A deterministic scatter with repeated coordinates (ties).
        let mut s = 12345u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) % 1000) as f64 / 10.0
        };
        let points: Vec<[f64; 3]> = (0..2000).map(|_| [r(), r(), r() * 0.1]).collect();
        let tree = PointTree::new(&points);
        assert_eq!(tree.len(), 2000);
        for _ in 0..500 {
            let q = [r(), r(), r() * 0.1];
            for max in [0.5, 3.0, 1e9] {
                let a = tree.nearest(q, max);
                let b = brute(&points, q, max);
                assert_eq!(a.map(|x| x.1), b.map(|x| x.1), "query {q:?} within {max}");
                if let (Some(a), Some(b)) = (a, b) {
                    assert_eq!(points[a.0], points[b.0]);
                }
            }
        }
    }

    #[test]
    fn empty_and_non_finite_points_give_no_neighbour() {
        let tree = PointTree::new(&[]);
        assert!(tree.is_empty());
        assert_eq!(tree.nearest([0.0; 3], 1e9), None);
        let tree = PointTree::new(&[[f64::NAN, 0.0, 0.0], [1.0, 0.0, 0.0]]);
        assert_eq!(tree.len(), 1);
        assert_eq!(tree.nearest([0.0; 3], 2.0), Some((1, 1.0)));
        assert_eq!(tree.nearest([0.0; 3], 0.5), None);
    }
}
