//! The triangle mesh type and its topology.
//!
//! A [`Mesh`] holds vertex positions (f64, in whatever frame and unit the
//! caller is working in), triangles as vertex-index triples (u32) and
//! optional per-vertex colours (RGB in [0, 1]). Vertex order is meaningful:
//! readers keep it exactly as in the file, and every operation that removes
//! vertices keeps the relative order of the survivors and reports the map.
//! Cleaning lives in [`clean`].

pub mod clean;

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// A triangle mesh with optional per-vertex colours.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Triangles, as indices into `positions`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex RGB colours in [0, 1], when the source has them.
    pub colors: Option<Vec<[f32; 3]>>,
}

/// Compressed vertex-to-vertex adjacency (the 1-ring of every vertex).
#[derive(Debug, Clone)]
pub struct Adjacency {
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
}

impl Adjacency {
    /// The 1-ring neighbours of vertex `v`, sorted by index.
    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.neighbours[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// The number of vertices.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// True when there are no vertices.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Mesh {
    /// A mesh from positions and triangles, without colours.
    pub fn new(positions: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        Mesh {
            positions,
            triangles,
            colors: None,
        }
    }

    /// The number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// The number of triangles.
    pub fn n_triangles(&self) -> usize {
        self.triangles.len()
    }

    /// Checks that every coordinate is finite, every triangle index is in
    /// range and the colour array (if any) has one entry per vertex.
    /// `context` names the mesh in the error.
    pub fn validate(&self, context: &str) -> Result<()> {
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(Error::input(
                context,
                format!(
                    "vertex {i} has a non-finite coordinate {:?}",
                    self.positions[i]
                ),
            ));
        }
        let n = self.positions.len() as u32;
        if let Some(t) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i >= n))
        {
            return Err(Error::input(
                context,
                format!(
                    "triangle {t} {:?} refers to a vertex beyond the {n} vertices",
                    self.triangles[t]
                ),
            ));
        }
        if let Some(c) = &self.colors {
            if c.len() != self.positions.len() {
                return Err(Error::input(
                    context,
                    format!("{} colours for {} vertices", c.len(), self.positions.len()),
                ));
            }
        }
        Ok(())
    }

    /// Axis-aligned bounding box (min, max). `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        let first = *self.positions.first()?;
        let mut lo = first;
        let mut hi = first;
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Area-weighted vertex normals (each triangle adds its unnormalised
    /// cross product, i.e. twice its area times its unit normal, to its three
    /// vertices), normalised. A vertex in no triangle, or whose triangles
    /// cancel, gets the zero vector.
    pub fn vertex_normals(&self) -> Vec<[f64; 3]> {
        vertex_normals(&self.positions, &self.triangles)
    }

    /// The 1-ring adjacency of every vertex.
    pub fn adjacency(&self) -> Adjacency {
        adjacency(self.positions.len(), &self.triangles)
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| 0.5 * norm(tri_cross(&self.positions, t)))
            .sum()
    }
}

/// Area-weighted vertex normals of `positions` under `triangles` (see
/// [`Mesh::vertex_normals`]).
pub fn vertex_normals(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<[f64; 3]> {
    let mut n = vec![[0.0f64; 3]; positions.len()];
    for t in triangles {
        let c = tri_cross(positions, t);
        for &v in t {
            let a = &mut n[v as usize];
            a[0] += c[0];
            a[1] += c[1];
            a[2] += c[2];
        }
    }
    for a in &mut n {
        let l = norm(*a);
        if l > 0.0 && l.is_finite() {
            a[0] /= l;
            a[1] /= l;
            a[2] /= l;
        } else {
            *a = [0.0; 3];
        }
    }
    n
}

/// Union-find over vertex indices. A set's root is always its smallest
/// member (the larger root joins the smaller), so roots do not depend on
/// the order of the unions.
pub(crate) struct VertexSets {
    parent: Vec<u32>,
}

impl VertexSets {
    /// `n` singleton sets.
    pub(crate) fn new(n: usize) -> Self {
        VertexSets {
            parent: (0..n as u32).collect(),
        }
    }

    /// The root of `v`'s set (with path halving).
    pub(crate) fn root(&mut self, mut v: u32) -> u32 {
        while self.parent[v as usize] != v {
            let up = self.parent[self.parent[v as usize] as usize];
            self.parent[v as usize] = up;
            v = up;
        }
        v
    }

    /// Joins the sets of `a` and `b`.
    pub(crate) fn join(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// The 1-ring adjacency of `n` vertices under `triangles`.
pub fn adjacency(n: usize, triangles: &[[u32; 3]]) -> Adjacency {
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(triangles.len() * 6);
    for t in triangles {
        for k in 0..3 {
            let a = t[k];
            let b = t[(k + 1) % 3];
            if a != b {
                pairs.push((a, b));
                pairs.push((b, a));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut offsets = vec![0u32; n + 1];
    for &(a, _) in &pairs {
        offsets[a as usize + 1] += 1;
    }
    for i in 0..n {
        offsets[i + 1] += offsets[i];
    }
    Adjacency {
        offsets,
        neighbours: pairs.into_iter().map(|(_, b)| b).collect(),
    }
}

/// (b - a) x (c - a) for triangle `t`.
pub fn tri_cross(p: &[[f64; 3]], t: &[u32; 3]) -> [f64; 3] {
    let a = p[t[0] as usize];
    let b = p[t[1] as usize];
    let c = p[t[2] as usize];
    cross(sub(b, a), sub(c, a))
}

/// Vector difference a - b.
#[inline]
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Vector sum a + b.
#[inline]
pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Scalar multiple s a.
#[inline]
pub fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Dot product.
#[inline]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product.
#[inline]
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean norm.
#[inline]
pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// The mean of `points` (the origin for none).
pub fn centroid(points: &[[f64; 3]]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for q in points {
        c = add(c, *q);
    }
    scale(c, 1.0 / points.len().max(1) as f64)
}

/// Euclidean distance.
#[inline]
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    #[test]
    fn adjacency_of_tetrahedron_is_complete() {
        let a = tetra().adjacency();
        for v in 0..4 {
            let n: Vec<u32> = (0..4u32).filter(|&u| u != v as u32).collect();
            assert_eq!(a.neighbours(v), &n[..]);
        }
    }

    #[test]
    fn normals_point_outward_and_area_is_exact() {
        let m = tetra();
        let n = m.vertex_normals();
        // Vertex 3 = (0,0,1): its normal leans toward +z.
        assert!(n[3][2] > 0.5);
        // Vertex 0 at the origin: the normal points into the negative octant.
        assert!(n[0].iter().all(|&c| c < 0.0));
        let expected = 1.5 + 0.5 * 3f64.sqrt();
        assert!((m.area() - expected).abs() < 1e-12);
    }

    #[test]
    fn validate_reports_bad_index_and_nan() {
        let mut m = tetra();
        m.triangles.push([0, 1, 9]);
        assert!(m
            .validate("t")
            .unwrap_err()
            .to_string()
            .contains("triangle 4"));
        let mut m = tetra();
        m.positions[2][1] = f64::NAN;
        assert!(m
            .validate("t")
            .unwrap_err()
            .to_string()
            .contains("vertex 2"));
    }
}
