//! Edge topology of a triangle soup: unique edges, the triangles around
//! each edge and the sorted 1-ring of every vertex; and the rims of a
//! mesh's holes ([`hole_vertices`]); the triangles around each vertex
//! ([`VertexTriangles`]).
//!
//! [`EdgeTopology`] is built in linear time (a counting sort of the
//! half-edges by their smaller vertex, then tiny per-vertex sorts), so the
//! feature code can afford it per face. Triangles that repeat a vertex
//! (`[a, a, b]`) have no edges here: they are skipped by every consumer.
//! Non-manifold edges (more than two triangles) and boundary edges (one
//! triangle) are kept and can be counted; orientation does not propagate
//! across non-manifold edges.

/// Unique undirected edges of a mesh and their incident half-edges.
///
/// Half-edge `3 t + k` of triangle `t` runs from `t[k]` to `t[(k + 1) % 3]`.
#[derive(Debug, Clone)]
pub struct EdgeTopology {
    n_vertices: usize,
    /// Unique edges `[lo, hi]` with `lo < hi`, sorted.
    edges: Vec<[u32; 2]>,
    /// `he_offsets[e]..he_offsets[e + 1]` indexes `he_list` for edge `e`.
    he_offsets: Vec<u32>,
    /// Half-edges grouped by edge, increasing within an edge.
    he_list: Vec<u32>,
    /// The edge of each half-edge; [`NO_EDGE`] for the half-edges of a
    /// triangle that repeats a vertex.
    he_edge: Vec<u32>,
}

/// No edge (a half-edge of a triangle that repeats a vertex).
pub const NO_EDGE: u32 = u32::MAX;

/// True when triangle `t` uses a vertex twice (it has no area and no
/// proper edges; every feature skips it).
pub fn repeats_vertex(t: &[u32; 3]) -> bool {
    t[0] == t[1] || t[1] == t[2] || t[0] == t[2]
}

impl EdgeTopology {
    /// The topology of `triangles` over `n_vertices` vertices. Indices
    /// must be below `n_vertices` (see [`crate::mesh::Mesh::validate`]).
    pub fn new(n_vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let n_he = triangles.len() * 3;
        // Counting sort of the half-edges by their smaller vertex.
        let mut count = vec![0u32; n_vertices + 1];
        for t in triangles.iter().filter(|t| !repeats_vertex(t)) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                count[a.min(b) as usize + 1] += 1;
            }
        }
        for i in 0..n_vertices {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        // (hi, half-edge) per slot.
        let mut slots = vec![(0u32, 0u32); count[n_vertices] as usize];
        for (ti, t) in triangles.iter().enumerate() {
            if repeats_vertex(t) {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let lo = a.min(b) as usize;
                slots[fill[lo] as usize] = (a.max(b), (3 * ti + k) as u32);
                fill[lo] += 1;
            }
        }
        let mut edges = Vec::with_capacity(slots.len() / 2 + 1);
        let mut he_offsets = Vec::with_capacity(slots.len() / 2 + 2);
        let mut he_list = Vec::with_capacity(slots.len());
        let mut he_edge = vec![NO_EDGE; n_he];
        he_offsets.push(0u32);
        for lo in 0..n_vertices {
            let bucket = &mut slots[count[lo] as usize..count[lo + 1] as usize];
            bucket.sort_unstable();
            let mut i = 0;
            while i < bucket.len() {
                let hi = bucket[i].0;
                let e = edges.len() as u32;
                edges.push([lo as u32, hi]);
                while i < bucket.len() && bucket[i].0 == hi {
                    he_list.push(bucket[i].1);
                    he_edge[bucket[i].1 as usize] = e;
                    i += 1;
                }
                he_offsets.push(he_list.len() as u32);
            }
        }
        EdgeTopology {
            n_vertices,
            edges,
            he_offsets,
            he_list,
            he_edge,
        }
    }

    /// The number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }

    /// The unique edges `[lo, hi]`, `lo < hi`, sorted.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// The half-edges (`3 t + k`) along edge `e`, increasing.
    pub fn edge_half_edges(&self, e: usize) -> &[u32] {
        &self.he_list[self.he_offsets[e] as usize..self.he_offsets[e + 1] as usize]
    }

    /// The edge of half-edge `h`, or [`NO_EDGE`].
    pub fn half_edge_edge(&self, h: usize) -> u32 {
        self.he_edge[h]
    }

    /// Edges with exactly one incident triangle.
    pub fn n_boundary_edges(&self) -> usize {
        (0..self.edges.len())
            .filter(|&e| self.edge_half_edges(e).len() == 1)
            .count()
    }

    /// Edges with more than two incident triangles.
    pub fn n_non_manifold_edges(&self) -> usize {
        (0..self.edges.len())
            .filter(|&e| self.edge_half_edges(e).len() > 2)
            .count()
    }

    /// Per vertex, true when it lies on a boundary edge.
    pub fn boundary_vertices(&self) -> Vec<bool> {
        let mut b = vec![false; self.n_vertices];
        for (e, &[lo, hi]) in self.edges.iter().enumerate() {
            if self.edge_half_edges(e).len() == 1 {
                b[lo as usize] = true;
                b[hi as usize] = true;
            }
        }
        b
    }

    /// The sorted 1-ring of every vertex, with the vertex itself inserted
    /// in order when `with_self` (the column pattern of a Laplacian), as
    /// compressed offsets and indices.
    pub fn vertex_rings(&self, with_self: bool) -> (Vec<u32>, Vec<u32>) {
        let n = self.n_vertices;
        let mut deg = vec![u32::from(with_self); n + 1];
        for &[lo, hi] in &self.edges {
            deg[lo as usize] += 1;
            deg[hi as usize] += 1;
        }
        let mut offsets = vec![0u32; n + 1];
        for i in 0..n {
            offsets[i + 1] = offsets[i] + deg[i];
        }
        let mut fill: Vec<u32> = offsets[..n].to_vec();
        let mut idx = vec![0u32; offsets[n] as usize];
        // Edges are sorted by (lo, hi): when bucket `v` starts, every
        // neighbour u < v of v has already been appended (from bucket u), so
        // appending v itself and then the neighbours w > v keeps each ring
        // sorted.
        let mut e = 0;
        for v in 0..n {
            if with_self {
                idx[fill[v] as usize] = v as u32;
                fill[v] += 1;
            }
            while e < self.edges.len() && self.edges[e][0] as usize == v {
                let w = self.edges[e][1] as usize;
                idx[fill[v] as usize] = w as u32;
                fill[v] += 1;
                idx[fill[w] as usize] = v as u32;
                fill[w] += 1;
                e += 1;
            }
        }
        (offsets, idx)
    }
}

/// The triangles around each vertex, as compressed rows in ascending
/// triangle order (every triangle listed under each of its corners; one
/// that repeats a vertex is listed twice under it).
#[derive(Debug, Clone)]
pub struct VertexTriangles {
    start: Vec<u32>,
    triangles: Vec<u32>,
}

impl VertexTriangles {
    /// The rows of `triangles` over `n_vertices` vertices.
    pub fn new(n_vertices: usize, triangles: &[[u32; 3]]) -> VertexTriangles {
        let n = n_vertices;
        let mut start = vec![0u32; n + 1];
        for t in triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; 3 * triangles.len()];
        for (ti, t) in triangles.iter().enumerate() {
            for &v in t {
                list[fill[v as usize] as usize] = ti as u32;
                fill[v as usize] += 1;
            }
        }
        VertexTriangles {
            start,
            triangles: list,
        }
    }

    /// The triangles around vertex `v`, ascending.
    pub fn of(&self, v: u32) -> &[u32] {
        let v = v as usize;
        &self.triangles[self.start[v] as usize..self.start[v + 1] as usize]
    }
}

/// The vertices of the boundary loops of `triangles` (over `n_vertices`
/// vertices) other than the longest (by edge count; ties to the loop of the
/// smallest vertex): on a face scan, the rims of its holes (eyes, an open
/// mouth) without the outer border. Sorted. A boundary edge is an edge of
/// exactly one triangle (triangles that repeat a vertex have none); a
/// boundary component is a connected set of boundary edges, so
/// non-manifold pinches join loops. The boundary edges come from one sort
/// of the edge keys (about 7 ms at 65,000 vertices).
pub fn hole_vertices(n_vertices: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let boundary = boundary_edges(
        triangles
            .iter()
            .filter(|t| !repeats_vertex(t))
            .flat_map(|t| (0..3).map(move |k| [t[k], t[(k + 1) % 3]])),
    );
    let mut sets = crate::mesh::VertexSets::new(n_vertices);
    for &[a, b] in &boundary {
        sets.join(a, b);
    }
    let mut edges_of: std::collections::BTreeMap<u32, usize> = Default::default();
    for &[a, _] in &boundary {
        *edges_of.entry(sets.root(a)).or_insert(0) += 1;
    }
    let outer = edges_of
        .iter()
        .max_by(|x, y| x.1.cmp(y.1).then(y.0.cmp(x.0)))
        .map(|(r, _)| *r);
    let mut out: Vec<u32> = boundary
        .iter()
        .flatten()
        .copied()
        .filter(|&v| Some(sets.root(v)) != outer)
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The undirected edges that occur exactly once among `edges` (each
/// `[a, b]` in either order), as `[lo, hi]`, sorted: the boundary edges
/// when `edges` are the triangles' sides.
pub fn boundary_edges(edges: impl Iterator<Item = [u32; 2]>) -> Vec<[u32; 2]> {
    let mut keys: Vec<u64> = edges
        .map(|[a, b]| (u64::from(a.min(b)) << 32) | u64::from(a.max(b)))
        .collect();
    keys.sort_unstable();
    let mut once = Vec::new();
    let mut i = 0;
    while i < keys.len() {
        let mut j = i + 1;
        while j < keys.len() && keys[j] == keys[i] {
            j += 1;
        }
        if j - i == 1 {
            once.push([(keys[i] >> 32) as u32, keys[i] as u32]);
        }
        i = j;
    }
    once
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tetrahedron_has_six_closed_edges_and_complete_rings() {
        let tris = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let t = EdgeTopology::new(4, &tris);
        assert_eq!(t.edges(), &[[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]);
        for e in 0..6 {
            assert_eq!(t.edge_half_edges(e).len(), 2);
        }
        assert_eq!(t.n_boundary_edges(), 0);
        let (off, idx) = t.vertex_rings(true);
        for v in 0..4 {
            assert_eq!(&idx[off[v] as usize..off[v + 1] as usize], &[0, 1, 2, 3]);
        }
        let (off, idx) = t.vertex_rings(false);
        assert_eq!(&idx[off[2] as usize..off[3] as usize], &[0, 1, 3]);
    }

    #[test]
    fn boundary_non_manifold_and_repeated_vertices_are_counted() {
        // Three triangles on edge (0, 1), plus a triangle repeating vertex 4.
        let tris = [[0, 1, 2], [1, 0, 3], [0, 1, 4], [4, 4, 2]];
        let t = EdgeTopology::new(6, &tris);
        assert_eq!(t.n_non_manifold_edges(), 1);
        let e01 = t.edges().iter().position(|e| *e == [0, 1]).unwrap();
        assert_eq!(t.edge_half_edges(e01), &[0, 3, 6]);
        for h in 9..12 {
            assert_eq!(t.half_edge_edge(h), NO_EDGE);
        }
        // Edges 0-2, 1-2, 0-3, 1-3, 0-4, 1-4 have one triangle each.
        assert_eq!(t.edges().len(), 7);
        assert_eq!(t.n_boundary_edges(), 6);
        let b = t.boundary_vertices();
        assert_eq!(b, vec![true, true, true, true, true, false]);
        let (off, idx) = t.vertex_rings(true);
        assert_eq!(&idx[off[2] as usize..off[3] as usize], &[0, 1, 2]);
        assert_eq!(&idx[off[5] as usize..off[6] as usize], &[5]);
    }

    /// A 6 x 6 grid of squares (7 x 7 vertices) with the 2 x 2 squares at
    /// its centre removed: the hole's rim is the 8 vertices around the
    /// centre vertex's 2-ring square, the outer border is left out; without
    /// the hole there are no hole vertices.
    #[test]
    fn the_rim_of_a_hole_is_found_and_the_outer_border_is_not() {
        let id = |i: u32, j: u32| i * 7 + j;
        let mut full = Vec::new();
        let mut holed = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                let quad = [
                    [id(i, j), id(i + 1, j), id(i + 1, j + 1)],
                    [id(i, j), id(i + 1, j + 1), id(i, j + 1)],
                ];
                full.extend(quad);
                if !((2..4).contains(&i) && (2..4).contains(&j)) {
                    holed.extend(quad);
                }
            }
        }
        assert!(hole_vertices(49, &full).is_empty());
        let rim = hole_vertices(49, &holed);
        // The boundary edges agree with the edge topology's count.
        assert_eq!(EdgeTopology::new(49, &holed).n_boundary_edges(), 24 + 8);
        let mut want: Vec<u32> = (2..5)
            .flat_map(|i| (2..5).map(move |j| (i, j)))
            .filter(|&(i, j)| (i, j) != (3, 3))
            .map(|(i, j)| id(i, j))
            .collect();
        want.sort_unstable();
        assert_eq!(rim, want);
    }
}
