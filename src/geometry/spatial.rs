//! Spatial queries on a triangle surface: closest point and ray casts.
//!
//! [`SurfaceIndex`] wraps parry's bounding-volume hierarchy over a mesh's
//! triangles and answers the two queries registration needs: the closest
//! surface point to a query point, and the nearest intersection of a line
//! (a ray cast both ways) with the surface. Both return the triangle, the
//! barycentric coordinates, and the surface normal interpolated from the
//! mesh's area-weighted vertex normals.

use crate::error::{Error, Result};
use crate::mesh::{self, Mesh};
use parry3d_f64::math::Vector;
use parry3d_f64::query::{PointQueryWithLocation, Ray};
use parry3d_f64::shape::composite_shape::CompositeShapeRef;
use parry3d_f64::shape::TriMesh;

/// A point on the indexed surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// The point.
    pub point: [f64; 3],
    /// Index of the triangle it lies on.
    pub triangle: u32,
    /// Barycentric coordinates in that triangle.
    pub bary: [f64; 3],
    /// Distance from the query point (closest point) or signed ray parameter
    /// (ray cast; negative when the hit is behind the origin).
    pub t: f64,
    /// Unit surface normal interpolated from the vertex normals.
    pub normal: [f64; 3],
}

/// A bounding-volume hierarchy over a mesh's triangles.
pub struct SurfaceIndex {
    trimesh: TriMesh,
    positions: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    normals: Vec<[f64; 3]>,
    border: Vec<bool>,
}

fn v(p: [f64; 3]) -> Vector {
    Vector::new(p[0], p[1], p[2])
}

impl SurfaceIndex {
    /// Indexes `mesh`. Fails when it has no triangles.
    pub fn new(mesh: &Mesh) -> Result<Self> {
        let trimesh = TriMesh::new(
            mesh.positions.iter().map(|&p| v(p)).collect(),
            mesh.triangles.clone(),
        )
        .map_err(|e| Error::input("surface index", format!("cannot index the mesh: {e:?}")))?;
        Ok(SurfaceIndex {
            trimesh,
            positions: mesh.positions.clone(),
            triangles: mesh.triangles.clone(),
            normals: mesh.vertex_normals(),
            border: border_triangles(&mesh.triangles),
        })
    }

    /// True when triangle `t` has a vertex on the mesh boundary (an edge
    /// used by one triangle only). Closest points there usually mean the
    /// query lies beyond the scanned area.
    pub fn on_border(&self, t: u32) -> bool {
        self.border[t as usize]
    }

    /// The indexed triangles.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The indexed positions.
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.positions
    }

    fn hit(&self, triangle: u32, point: [f64; 3], t: f64) -> SurfaceHit {
        let tri = self.triangles[triangle as usize];
        let bary = barycentric(
            point,
            self.positions[tri[0] as usize],
            self.positions[tri[1] as usize],
            self.positions[tri[2] as usize],
        );
        let mut n = [0.0; 3];
        for k in 0..3 {
            n = mesh::add(n, mesh::scale(self.normals[tri[k] as usize], bary[k]));
        }
        let l = mesh::norm(n);
        let normal = if l > 1e-12 {
            mesh::scale(n, 1.0 / l)
        } else {
            let c = mesh::tri_cross(&self.positions, &tri);
            let lc = mesh::norm(c);
            if lc > 0.0 {
                mesh::scale(c, 1.0 / lc)
            } else {
                [0.0; 3]
            }
        };
        SurfaceHit {
            point,
            triangle,
            bary,
            t,
            normal,
        }
    }

    /// The closest surface point to `p`.
    pub fn closest(&self, p: [f64; 3]) -> SurfaceHit {
        let (proj, (tri, _)) = self
            .trimesh
            .project_local_point_and_get_location(v(p), false);
        let q = [proj.point.x, proj.point.y, proj.point.z];
        self.hit(tri, q, mesh::dist(p, q))
    }

    /// [`SurfaceIndex::closest`], given an upper bound of the distance:
    /// the same hit, found faster the tighter the bound. The hierarchy is
    /// searched depth first, nearer box first, and a candidate replaces the
    /// best only when strictly nearer; a bound above the true distance
    /// prunes only boxes that cannot hold the nearest triangle, so the
    /// triangle found first among equally near ones is the same (the tests
    /// check it hit for hit). A bound that is not above the distance, or
    /// not finite, falls back to the unbounded search.
    pub fn closest_within(&self, p: [f64; 3], bound: f64) -> SurfaceHit {
        // The bound is widened by a relative 1e-9 and an absolute 1e-9 mm,
        // so that a bound computed as exactly the distance (the rounding
        // of another sum) still lies above it.
        let max = bound * (1.0 + 1e-9) + 1e-9;
        if max.is_finite() {
            if let Some((proj, (tri, _))) = self
                .trimesh
                .project_local_point_and_get_location_with_max_dist(v(p), false, max)
            {
                let q = [proj.point.x, proj.point.y, proj.point.z];
                return self.hit(tri, q, mesh::dist(p, q));
            }
        }
        self.closest(p)
    }

    /// The nearest intersection of the line through `origin` along `dir`
    /// (a unit vector) with the surface, looking both ways up to `max_t`.
    /// The hit's `t` is negative when it lies along `-dir`. The cast
    /// backwards looks no farther than the forward hit (a hit as far back
    /// as forward loses the tie anyway); as in
    /// [`SurfaceIndex::closest_within`], the bound only prunes.
    pub fn ray_both_ways(&self, origin: [f64; 3], dir: [f64; 3], max_t: f64) -> Option<SurfaceHit> {
        let fwd = self.cast(origin, dir, max_t);
        let back_max = fwd.as_ref().map_or(max_t, |f| f.t.min(max_t));
        let back = self.cast(origin, mesh::scale(dir, -1.0), back_max);
        match (fwd, back) {
            (Some(f), Some(b)) => Some(if f.t <= b.t { f } else { flip(b) }),
            (Some(f), None) => Some(f),
            (None, Some(b)) => Some(flip(b)),
            (None, None) => None,
        }
    }

    /// The first intersection of the ray `origin + t dir`, `0 <= t <= max_t`.
    pub fn cast(&self, origin: [f64; 3], dir: [f64; 3], max_t: f64) -> Option<SurfaceHit> {
        let ray = Ray::new(v(origin), v(dir));
        // The composite query returns the triangle and the parameter
        // without computing parry's face normal (we interpolate our own).
        let (tri, t) = CompositeShapeRef(&self.trimesh).cast_local_ray(&ray, max_t, false)?;
        let point = mesh::add(origin, mesh::scale(dir, t));
        Some(self.hit(tri, point, t))
    }
}

/// Closest surface points by a scan of the triangles, for a handful of
/// queries on a mesh where building a [`SurfaceIndex`] would cost more than
/// the queries (the expert landmark rules snap about ten points to a
/// 65,000-vertex scan: 1 ms, against 40 ms for the hierarchy). Exact: a
/// triangle is projected onto (by parry) unless its first vertex is
/// farther from the query than the best distance so far plus the longest
/// edge, which bounds every point of it.
pub struct SurfaceScan<'a> {
    positions: &'a [[f64; 3]],
    triangles: &'a [[u32; 3]],
    longest_edge: f64,
}

impl<'a> SurfaceScan<'a> {
    /// Prepares `mesh` (its longest edge; no copy).
    pub fn new(mesh: &'a Mesh) -> Self {
        let mut longest_edge: f64 = 0.0;
        for t in &mesh.triangles {
            for k in 0..3 {
                let d = mesh::dist(
                    mesh.positions[t[k] as usize],
                    mesh.positions[t[(k + 1) % 3] as usize],
                );
                if d > longest_edge {
                    longest_edge = d;
                }
            }
        }
        SurfaceScan {
            positions: &mesh.positions,
            triangles: &mesh.triangles,
            longest_edge,
        }
    }

    /// The closest surface point to `p`, or `p` itself when there is no
    /// surface (no triangles).
    pub fn snap(&self, p: [f64; 3]) -> [f64; 3] {
        self.closest(p).map_or(p, |(q, _)| q)
    }

    /// The closest surface point to `p` and its triangle (the lowest index
    /// among equally close ones); `None` without triangles.
    pub fn closest(&self, p: [f64; 3]) -> Option<([f64; 3], u32)> {
        use parry3d_f64::query::PointQuery;
        // A first bound: the nearest vertex.
        let mut best = self
            .triangles
            .iter()
            .map(|t| mesh::dist(p, self.positions[t[0] as usize]))
            .fold(f64::INFINITY, f64::min);
        let mut out = None;
        for (k, t) in self.triangles.iter().enumerate() {
            let a = self.positions[t[0] as usize];
            if mesh::dist(p, a) - self.longest_edge > best {
                continue;
            }
            let tri = parry3d_f64::shape::Triangle::new(
                v(a),
                v(self.positions[t[1] as usize]),
                v(self.positions[t[2] as usize]),
            );
            let q = tri.project_local_point(v(p), false).point;
            let q = [q.x, q.y, q.z];
            let d = mesh::dist(p, q);
            if d < best || (d == best && out.is_none()) {
                best = d;
                out = Some((q, k as u32));
            }
        }
        out
    }
}

/// For every triangle, whether one of its vertices lies on a boundary edge.
pub fn border_triangles(triangles: &[[u32; 3]]) -> Vec<bool> {
    let sides = triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| [t[k], t[(k + 1) % 3]]));
    let boundary_vertex: std::collections::HashSet<u32> = super::topology::boundary_edges(sides)
        .into_iter()
        .flatten()
        .collect();
    triangles
        .iter()
        .map(|t| t.iter().any(|v| boundary_vertex.contains(v)))
        .collect()
}

fn flip(mut h: SurfaceHit) -> SurfaceHit {
    h.t = -h.t;
    h
}

/// Barycentric coordinates of `p` (assumed in or near the plane of a, b, c)
/// with respect to the triangle; a degenerate triangle gives weights on its
/// nearest vertex.
pub fn barycentric(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let v0 = mesh::sub(b, a);
    let v1 = mesh::sub(c, a);
    let v2 = mesh::sub(p, a);
    let d00 = mesh::dot(v0, v0);
    let d01 = mesh::dot(v0, v1);
    let d11 = mesh::dot(v1, v1);
    let d20 = mesh::dot(v2, v0);
    let d21 = mesh::dot(v2, v1);
    let den = d00 * d11 - d01 * d01;
    if den.abs() <= 1e-300 || !den.is_finite() {
        let ds = [mesh::dist(p, a), mesh::dist(p, b), mesh::dist(p, c)];
        let mut w = [0.0; 3];
        let k = (0..3).min_by(|&i, &j| ds[i].total_cmp(&ds[j])).unwrap_or(0);
        w[k] = 1.0;
        return w;
    }
    let vv = (d11 * d20 - d01 * d21) / den;
    let ww = (d00 * d21 - d01 * d20) / den;
    [1.0 - vv - ww, vv, ww]
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn square() -> Mesh {
        Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn closest_point_on_a_square_is_the_projection() {
        let idx = SurfaceIndex::new(&square()).unwrap();
        let h = idx.closest([0.25, 0.5, 2.0]);
        assert!(mesh::dist(h.point, [0.25, 0.5, 0.0]) < 1e-12);
        assert!((h.t - 2.0).abs() < 1e-12);
        assert!((h.normal[2] - 1.0).abs() < 1e-12);
        let s: f64 = h.bary.iter().sum();
        assert!((s - 1.0).abs() < 1e-12);
    }

    /// A 30 x 30 bumpy grid, spacing 1 (also the measurement's tests' surface).
    pub(crate) fn bumpy() -> Mesh {
        let n = 30;
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (i as f64, j as f64);
                pos.push([x, y, (0.7 * x).sin() * (0.5 * y).cos()]);
            }
        }
        let mut tris = Vec::new();
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                let a = (i * n + j) as u32;
                tris.push([a, a + n as u32, a + 1]);
                tris.push([a + 1, a + n as u32, a + n as u32 + 1]);
            }
        }
        Mesh::new(pos, tris)
    }

    /// Queries above, below and beside the bumpy grid, some on its
    /// vertices and edges (where triangles tie).
    fn queries() -> Vec<[f64; 3]> {
        let mut q: Vec<[f64; 3]> = (0..300)
            .map(|k| {
                let f = k as f64;
                [
                    (f * 0.37).rem_euclid(34.0) - 2.0,
                    (f * 0.71).rem_euclid(34.0) - 2.0,
                    (f * 0.13).sin() * 4.0,
                ]
            })
            .collect();
        q.extend((0..40).map(|k| [(k % 29) as f64, (k / 2) as f64, 2.0]));
        q.extend((0..40).map(|k| [(k % 29) as f64 + 0.5, (k / 2) as f64, -1.5]));
        q
    }

    #[test]
    fn a_bounded_closest_point_is_the_same_hit() {
        let m = bumpy();
        let idx = SurfaceIndex::new(&m).unwrap();
        for p in queries() {
            let h = idx.closest(p);
            // Exactly the distance, above it, far above it, below it and
            // not finite: the same hit, bit for bit.
            for bound in [h.t, h.t + 0.01, h.t * 3.0 + 5.0, h.t * 0.5, f64::NAN] {
                assert_eq!(
                    idx.closest_within(p, bound),
                    h,
                    "query {p:?}, bound {bound}"
                );
            }
        }
    }

    #[test]
    fn a_cast_both_ways_is_the_nearer_of_two_full_casts() {
        let m = bumpy();
        let idx = SurfaceIndex::new(&m).unwrap();
        for (k, p) in queries().into_iter().enumerate() {
            let f = k as f64;
            let d = [(f * 0.3).sin() * 0.4, (f * 0.7).cos() * 0.4, 1.0];
            let d = mesh::scale(d, 1.0 / mesh::norm(d));
            for max_t in [10.0, 1.5] {
                let fwd = idx.cast(p, d, max_t);
                let back = idx.cast(p, mesh::scale(d, -1.0), max_t);
                let want = match (fwd, back) {
                    (Some(f), Some(b)) => Some(if f.t <= b.t { f } else { flip(b) }),
                    (Some(f), None) => Some(f),
                    (None, Some(b)) => Some(flip(b)),
                    (None, None) => None,
                };
                assert_eq!(idx.ray_both_ways(p, d, max_t), want, "ray {p:?} {d:?}");
            }
        }
    }

    #[test]
    fn surface_scan_agrees_with_the_index() {
        // A bumpy grid, queried above, below and beside it.
        let m = bumpy();
        let idx = SurfaceIndex::new(&m).unwrap();
        let scan = SurfaceScan::new(&m);
        for k in 0..200 {
            let f = k as f64;
            let p = [
                (f * 0.37).rem_euclid(34.0) - 2.0,
                (f * 0.71).rem_euclid(34.0) - 2.0,
                (f * 0.13).sin() * 4.0,
            ];
            let a = idx.closest(p);
            let (q, _) = scan.closest(p).unwrap();
            assert!(
                (mesh::dist(p, q) - a.t).abs() < 1e-9,
                "query {p:?}: scan {} index {}",
                mesh::dist(p, q),
                a.t
            );
        }
        let empty = Mesh::new(vec![], vec![]);
        assert!(SurfaceScan::new(&empty).closest([0.0; 3]).is_none());
        assert_eq!(
            SurfaceScan::new(&empty).snap([1.0, 2.0, 3.0]),
            [1.0, 2.0, 3.0]
        );
        assert_eq!(
            scan.snap([5.0, 5.0, 9.0]),
            scan.closest([5.0, 5.0, 9.0]).unwrap().0
        );
    }

    #[test]
    fn ray_both_ways_finds_the_nearer_side() {
        let idx = SurfaceIndex::new(&square()).unwrap();
        let h = idx
            .ray_both_ways([0.5, 0.25, 0.3], [0., 0., 1.], 10.0)
            .unwrap();
        assert!((h.t + 0.3).abs() < 1e-12);
        assert!(mesh::dist(h.point, [0.5, 0.25, 0.0]) < 1e-12);
        assert!(idx
            .ray_both_ways([5.0, 5.0, 0.3], [0., 0., 1.], 10.0)
            .is_none());
        assert!(idx
            .ray_both_ways([0.5, 0.25, 3.0], [0., 0., 1.], 1.0)
            .is_none());
    }
}
