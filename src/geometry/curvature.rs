//! Principal curvatures and directions by Rusinkiewicz's method
//! ("Estimating curvatures and their derivatives on triangle meshes",
//! 3DPVT 2004), and the quantities derived from them (thesis 4.2.1).
//!
//! Per face, the second fundamental form `II` (a symmetric 2×2 tensor in
//! an orthonormal frame of the face's plane) is fitted by least squares to
//! the three edges: `II · e = Δn` for each edge `e` and the difference `Δn`
//! of the vertex normals at its ends (six equations, three unknowns). Each
//! vertex then averages the tensors of its faces after rotating its own
//! tangent frame into the face's plane, weighted by its Voronoi area in
//! the face (the "mixed" area of Meyer et al. 2003: the circumcentric
//! Voronoi region, or half or a quarter of the triangle when it is
//! obtuse). The eigen-decomposition of the average gives `k1 >= k2` and
//! their directions.
//!
//! Sign convention: curvature is positive where the surface bends away
//! from its normal (a sphere with outward normals has `k1 = k2 = +1/r`).
//! With outward normals (see [`super::normals`]) the nose tip is convex
//! (both positive) and the inner eye corners are concave (both negative).
//!
//! Shape index (thesis eq. 4.2, with this sign convention and `k1 >= k2`):
//! `SI = 1/2 + (1/π) atan2(k1 + k2, k1 − k2)` in `[0, 1]`: 1 is a
//! spherical cap (convex, the nose tip), 0.75 a ridge, 0.5 a symmetric
//! saddle, 0.25 a rut (valley), 0 a spherical cup (concave, the inner eye
//! corners). `atan2` makes the umbilic case `k1 = k2` exact (0 or 1) and a
//! plane (`k1 = k2 = 0`) reads 0.5. Curvatures below `1e-9 / (mean edge
//! length)`, rounding noise on a flat patch, are reported as exactly zero,
//! so that flat regions read 0.5 rather than a shape index set by noise.
//!
//! Bad input: faces with no area, or whose least-squares system is
//! singular, get no weight; a vertex left with no weight or no normal gets
//! zero curvature and is counted in [`Curvatures::undefined`].

use super::topology::repeats_vertex;
use crate::mesh::{cross, dot, norm, scale, sub};
use serde::{Deserialize, Serialize};

/// Per-vertex principal curvatures and directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curvatures {
    /// Maximum principal curvature (1 / length unit).
    pub k1: Vec<f64>,
    /// Minimum principal curvature, `k2 <= k1`.
    pub k2: Vec<f64>,
    /// Unit direction of `k1` in the tangent plane (zero where undefined).
    pub dir1: Vec<[f64; 3]>,
    /// Unit direction of `k2`, `normal × dir1` (zero where undefined).
    pub dir2: Vec<[f64; 3]>,
    /// Vertices without an estimate (zero curvature reported).
    pub undefined: usize,
}

impl Curvatures {
    /// Gaussian curvature `K = k1 k2` per vertex.
    pub fn gaussian(&self) -> Vec<f64> {
        self.k1.iter().zip(&self.k2).map(|(a, b)| a * b).collect()
    }

    /// Mean curvature `H = (k1 + k2) / 2` per vertex (positive where convex).
    pub fn mean(&self) -> Vec<f64> {
        self.k1
            .iter()
            .zip(&self.k2)
            .map(|(a, b)| 0.5 * (a + b))
            .collect()
    }

    /// Shape index per vertex (see [`shape_index`]).
    pub fn shape_index(&self) -> Vec<f64> {
        self.k1
            .iter()
            .zip(&self.k2)
            .map(|(&a, &b)| shape_index(a, b))
            .collect()
    }
}

/// Shape index of thesis eq. 4.2 for `k1 >= k2` in this module's sign
/// convention: 1 = cap, 0.5 = saddle or plane, 0 = cup.
pub fn shape_index(k1: f64, k2: f64) -> f64 {
    let (a, b) = if k1 >= k2 { (k1, k2) } else { (k2, k1) };
    0.5 + (a + b).atan2(a - b) / std::f64::consts::PI
}

/// Voronoi ("mixed") area of each corner of each triangle (Meyer et al.
/// 2003): for a non-obtuse triangle the part of the triangle closer to the
/// corner than to the others; for an obtuse one, half the area at the
/// obtuse corner and a quarter at the others. The three sum to the
/// triangle's area. Triangles that repeat a vertex get zeros.
pub fn corner_areas(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<[f64; 3]> {
    triangles
        .iter()
        .map(|t| {
            if repeats_vertex(t) {
                return [0.0; 3];
            }
            let p = t.map(|i| positions[i as usize]);
            triangle_corner_areas(&p)
        })
        .collect()
}

fn triangle_corner_areas(p: &[[f64; 3]; 3]) -> [f64; 3] {
    // e[k]: edge opposite corner k.
    let e = [sub(p[2], p[1]), sub(p[0], p[2]), sub(p[1], p[0])];
    let n2 = norm(cross(e[0], e[1]));
    if !(n2 > 0.0 && n2.is_finite()) {
        return [0.0; 3];
    }
    let area = 0.5 * n2;
    // dot of the two edges leaving corner k: -e[k+1] . e[k+2] reversed signs.
    let d = [
        -dot(e[1], e[2]), // at corner 0: (p1 - p0) . (p2 - p0)
        -dot(e[2], e[0]),
        -dot(e[0], e[1]),
    ];
    for k in 0..3 {
        if d[k] < 0.0 {
            let mut a = [0.25 * area; 3];
            a[k] = 0.5 * area;
            return a;
        }
    }
    // cot of the angle at corner k is d[k] / n2.
    let l2 = [dot(e[0], e[0]), dot(e[1], e[1]), dot(e[2], e[2])];
    std::array::from_fn(|k| {
        let (j, i) = ((k + 1) % 3, (k + 2) % 3);
        // Edge k-j is opposite i, edge k-i is opposite j.
        (l2[i] * d[i] + l2[j] * d[j]) / (8.0 * n2)
    })
}

/// A unit vector perpendicular to `n` (any; deterministic).
fn perpendicular(n: [f64; 3]) -> [f64; 3] {
    let axis = if n[0].abs() <= n[1].abs() && n[0].abs() <= n[2].abs() {
        [1.0, 0.0, 0.0]
    } else if n[1].abs() <= n[2].abs() {
        [0.0, 1.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    };
    let c = cross(n, axis);
    scale(c, 1.0 / norm(c))
}

/// Rotates `x` by the rotation taking unit `a` to unit `b` about `a × b`
/// (`c = a · b > -1`).
#[inline]
fn rotate(x: [f64; 3], a: [f64; 3], b: [f64; 3], c: f64) -> [f64; 3] {
    let v = cross(a, b);
    let vx = cross(v, x);
    let vvx = cross(v, vx);
    let s = 1.0 / (1.0 + c);
    [
        x[0] + vx[0] + s * vvx[0],
        x[1] + vx[1] + s * vvx[1],
        x[2] + vx[2] + s * vvx[2],
    ]
}

/// Principal curvatures of `positions` under oriented `triangles`, given
/// unit vertex `normals` (zero vectors mark undefined normals).
pub fn principal_curvatures(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    normals: &[[f64; 3]],
) -> Curvatures {
    let n = positions.len();
    // Tangent frame per vertex: pu from the first edge seen, then made
    // perpendicular to the normal.
    let mut pu = vec![[0.0f64; 3]; n];
    let mut seen = vec![false; n];
    for t in triangles {
        if repeats_vertex(t) {
            continue;
        }
        for k in 0..3 {
            let v = t[k] as usize;
            if !seen[v] {
                seen[v] = true;
                pu[v] = sub(positions[t[(k + 1) % 3] as usize], positions[v]);
            }
        }
    }
    let mut pv = vec![[0.0f64; 3]; n];
    for v in 0..n {
        let nv = normals[v];
        if dot(nv, nv) == 0.0 {
            pu[v] = [0.0; 3];
            continue;
        }
        let u = sub(pu[v], scale(nv, dot(pu[v], nv)));
        let l = norm(u);
        pu[v] = if l > 1e-12 * norm(pu[v]) && l.is_finite() {
            scale(u, 1.0 / l)
        } else {
            perpendicular(nv)
        };
        pv[v] = cross(nv, pu[v]);
    }
    // Accumulated tensor [E, F, G] and weight per vertex.
    let mut acc = vec![[0.0f64; 4]; n];
    let mut edge_sum = 0.0;
    let mut edge_count = 0usize;
    for t in triangles {
        if repeats_vertex(t) {
            continue;
        }
        let p = t.map(|i| positions[i as usize]);
        let nn = t.map(|i| normals[i as usize]);
        if nn.iter().any(|v| dot(*v, *v) == 0.0) {
            continue;
        }
        let e = [sub(p[2], p[1]), sub(p[0], p[2]), sub(p[1], p[0])];
        let nf = cross(e[0], e[1]);
        let lf = norm(nf);
        let l0 = norm(e[0]);
        if !(lf > 0.0 && l0 > 0.0 && lf.is_finite()) {
            continue;
        }
        edge_sum += l0;
        edge_count += 1;
        let nf = scale(nf, 1.0 / lf);
        let tu = scale(e[0], 1.0 / l0);
        let tv = cross(nf, tu);
        // Normal equations of the 6x3 least-squares fit of (e, f, g).
        let mut a = [0.0f64; 5]; // a00 a01 a11 a12 a22 (a02 = 0)
        let mut r = [0.0f64; 3];
        for k in 0..3 {
            let dn = sub(nn[(k + 2) % 3], nn[(k + 1) % 3]);
            let u = dot(e[k], tu);
            let v = dot(e[k], tv);
            let (dt, db) = (dot(dn, tu), dot(dn, tv));
            a[0] += u * u;
            a[1] += u * v;
            a[2] += u * u + v * v;
            a[3] += u * v;
            a[4] += v * v;
            r[0] += u * dt;
            r[1] += v * dt + u * db;
            r[2] += v * db;
        }
        let Some([fe, ff, fg]) = solve3(a[0], a[1], a[2], a[3], a[4], r) else {
            continue;
        };
        let ca = triangle_corner_areas(&p);
        for k in 0..3 {
            let v = t[k] as usize;
            let w = ca[k];
            if !(w > 0.0) {
                continue;
            }
            let c = dot(normals[v], nf);
            if !(c > -1.0 + 1e-12) {
                // The face is folded against the vertex normal.
                continue;
            }
            let ru = rotate(pu[v], normals[v], nf, c);
            let rv = rotate(pv[v], normals[v], nf, c);
            let (u1, v1) = (dot(ru, tu), dot(ru, tv));
            let (u2, v2) = (dot(rv, tu), dot(rv, tv));
            let ee = fe * u1 * u1 + 2.0 * ff * u1 * v1 + fg * v1 * v1;
            let fff = fe * u1 * u2 + ff * (u1 * v2 + v1 * u2) + fg * v1 * v2;
            let gg = fe * u2 * u2 + 2.0 * ff * u2 * v2 + fg * v2 * v2;
            let s = &mut acc[v];
            s[0] += w * ee;
            s[1] += w * fff;
            s[2] += w * gg;
            s[3] += w;
        }
    }
    // Curvature below rounding level (relative to the mean edge length)
    // is read as exactly zero, so that flat regions have a stable shape
    // index (0.5) instead of one set by rounding noise.
    let flat = if edge_count > 0 {
        1e-9 * edge_count as f64 / edge_sum
    } else {
        0.0
    };
    let mut out = Curvatures {
        k1: vec![0.0; n],
        k2: vec![0.0; n],
        dir1: vec![[0.0; 3]; n],
        dir2: vec![[0.0; 3]; n],
        undefined: 0,
    };
    for v in 0..n {
        let [se, sf, sg, w] = acc[v];
        if !(w > 0.0) || dot(normals[v], normals[v]) == 0.0 {
            out.undefined += 1;
            continue;
        }
        let (e, f, g) = (se / w, sf / w, sg / w);
        if !(e.is_finite() && f.is_finite() && g.is_finite()) {
            out.undefined += 1;
            continue;
        }
        let h = 0.5 * (e + g);
        let d = (0.25 * (e - g) * (e - g) + f * f).sqrt();
        if (h + d).abs() > flat || (h - d).abs() > flat {
            out.k1[v] = h + d;
            out.k2[v] = h - d;
        }
        let phi = 0.5 * (2.0 * f).atan2(e - g);
        let (s, c) = phi.sin_cos();
        let d1 = [
            c * pu[v][0] + s * pv[v][0],
            c * pu[v][1] + s * pv[v][1],
            c * pu[v][2] + s * pv[v][2],
        ];
        out.dir1[v] = d1;
        out.dir2[v] = cross(normals[v], d1);
    }
    out
}

/// Solves the symmetric system `[[a00, a01, 0], [a01, a11, a12], [0, a12,
/// a22]] x = r` by Cramer's rule; `None` when it is (nearly) singular.
fn solve3(a00: f64, a01: f64, a11: f64, a12: f64, a22: f64, r: [f64; 3]) -> Option<[f64; 3]> {
    let det = a00 * (a11 * a22 - a12 * a12) - a01 * a01 * a22;
    let tr = (a00 + a11 + a22) / 3.0;
    if !(det > 1e-10 * tr * tr * tr) || !det.is_finite() {
        return None;
    }
    // Cofactors of the symmetric matrix (a02 = 0).
    let c00 = a11 * a22 - a12 * a12;
    let c01 = -(a01 * a22);
    let c02 = a01 * a12;
    let c11 = a00 * a22;
    let c12 = -(a00 * a12);
    let c22 = a00 * a11 - a01 * a01;
    let x = [
        (c00 * r[0] + c01 * r[1] + c02 * r[2]) / det,
        (c01 * r[0] + c11 * r[1] + c12 * r[2]) / det,
        (c02 * r[0] + c12 * r[1] + c22 * r[2]) / det,
    ];
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::normals::{vertex_normals, NormalWeighting};
    use crate::geometry::primitives;

    #[test]
    fn corner_areas_sum_to_the_triangle_area() {
        for p in [
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, 0.8, 0.0]],
            [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [2.0, 0.2, 0.0]], // obtuse
        ] {
            let a = triangle_corner_areas(&p);
            let area = 0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
            assert!((a.iter().sum::<f64>() - area).abs() < 1e-14);
            assert!(a.iter().all(|&x| x > 0.0));
        }
        // Equilateral: a third each.
        let s = 3f64.sqrt() / 2.0;
        let a = triangle_corner_areas(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, s, 0.0]]);
        for x in a {
            assert!((x - s / 6.0).abs() < 1e-14);
        }
    }

    #[test]
    fn shape_index_reads_caps_cups_ridges_and_saddles() {
        assert_eq!(shape_index(1.0, 1.0), 1.0);
        assert_eq!(shape_index(-1.0, -1.0), 0.0);
        assert_eq!(shape_index(0.0, 0.0), 0.5);
        assert!((shape_index(1.0, -1.0) - 0.5).abs() < 1e-15);
        assert!((shape_index(1.0, 0.0) - 0.75).abs() < 1e-15);
        assert!((shape_index(0.0, -1.0) - 0.25).abs() < 1e-15);
    }

    #[test]
    fn a_sphere_is_exact_with_max_normals() {
        let m = primitives::icosphere(3, 2.0);
        let n = vertex_normals(&m.positions, &m.triangles, NormalWeighting::Max);
        let c = principal_curvatures(&m.positions, &m.triangles, &n.normals);
        assert_eq!(c.undefined, 0);
        for v in 0..m.n_vertices() {
            assert!((c.k1[v] - 0.5).abs() < 1e-9, "{}", c.k1[v]);
            assert!((c.k2[v] - 0.5).abs() < 1e-9, "{}", c.k2[v]);
        }
    }

    #[test]
    fn degenerate_faces_are_skipped() {
        let pos = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [9.0, 9.0, 9.0],
        ];
        let tris = vec![[0, 1, 2], [0, 1, 3], [3, 3, 1]];
        let n = vertex_normals(&pos, &tris, NormalWeighting::Max);
        let c = principal_curvatures(&pos, &tris, &n.normals);
        assert!(c.k1.iter().chain(&c.k2).all(|x| x.is_finite()));
        assert_eq!(c.undefined, 2); // vertex 2 (only a collinear face) and 4
        assert_eq!(c.k1[0], 0.0);
    }
}
