//! Mesh cleaning: the repairs a raw scan needs before anything else.
//!
//! In order: exact duplicate vertices are merged into their first
//! occurrence; triangles with a repeated vertex or zero area are dropped;
//! duplicate triangles (the same three vertices in any order) keep their
//! first occurrence; small connected components are dropped (by default all
//! but the largest, counted in triangles); vertices no triangle uses are
//! dropped. Survivors keep their relative order from the file, and
//! [`Cleaned::kept`] maps every output vertex to its input index, so that a
//! user can always go back to the scan as delivered.

use super::Mesh;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// The cleaning settings (`[clean]` in a recipe).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CleanParams {
    /// "largest" (default) keeps the largest connected component; "all" keeps all.
    pub components: KeepComponents,
}

/// Which connected components survive cleaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum KeepComponents {
    /// Only the component with the most triangles (the face); ties go to the
    /// component holding the lowest vertex index.
    #[default]
    Largest,
    /// Every component.
    All,
}

/// What cleaning removed, per category.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CleanReport {
    /// Vertices merged into an earlier vertex at the same position.
    pub duplicate_vertices: u32,
    /// Triangles with a repeated vertex or zero area.
    pub degenerate_triangles: u32,
    /// Triangles with the same vertex set as an earlier one.
    pub duplicate_triangles: u32,
    /// Triangles in dropped components.
    pub component_triangles: u32,
    /// Vertices in dropped components.
    pub component_vertices: u32,
    /// Vertices no triangle referenced (in the input, or after the above).
    pub unreferenced_vertices: u32,
}

/// A cleaned mesh with its report and vertex map.
#[derive(Debug, Clone)]
pub struct Cleaned {
    /// The cleaned mesh.
    pub mesh: Mesh,
    /// For every output vertex, its index in the input.
    pub kept: Vec<u32>,
    /// What was removed.
    pub report: CleanReport,
}

/// Cleans `mesh` (see the module documentation).
pub fn clean(mesh: &Mesh, keep: KeepComponents) -> Cleaned {
    let n = mesh.positions.len();
    let mut report = CleanReport::default();

    // 1. Merge exact duplicates (bitwise-equal coordinates; -0.0 == 0.0).
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(n);
    let mut rep = vec![0u32; n];
    for (i, p) in mesh.positions.iter().enumerate() {
        let key = p.map(|c| if c == 0.0 { 0u64 } else { c.to_bits() });
        let r = *first.entry(key).or_insert(i as u32);
        if r != i as u32 {
            report.duplicate_vertices += 1;
        }
        rep[i] = r;
    }

    // 2 and 3. Degenerate and duplicate triangles.
    let mut seen: HashMap<[u32; 3], ()> = HashMap::with_capacity(mesh.triangles.len());
    let mut tris: Vec<[u32; 3]> = Vec::with_capacity(mesh.triangles.len());
    for t in &mesh.triangles {
        let t = t.map(|i| rep[i as usize]);
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            report.degenerate_triangles += 1;
            continue;
        }
        let c = super::tri_cross(&mesh.positions, &t);
        if super::norm(c) == 0.0 {
            report.degenerate_triangles += 1;
            continue;
        }
        let mut key = t;
        key.sort_unstable();
        if seen.insert(key, ()).is_some() {
            report.duplicate_triangles += 1;
            continue;
        }
        tris.push(t);
    }

    // 4. Connected components over triangles (union-find on vertices).
    if keep == KeepComponents::Largest && !tris.is_empty() {
        // Each set's root is its smallest vertex, whatever the union order.
        let mut sets = super::VertexSets::new(n);
        for t in &tris {
            for &v in &t[1..] {
                sets.join(t[0], v);
            }
        }
        let mut count: HashMap<u32, u32> = HashMap::new();
        let roots: Vec<u32> = tris.iter().map(|t| sets.root(t[0])).collect();
        for &r in &roots {
            *count.entry(r).or_insert(0) += 1;
        }
        let best = count
            .iter()
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
            .map(|(r, _)| *r)
            .unwrap_or(0);
        let mut in_dropped = vec![false; n];
        let mut kept_tris = Vec::with_capacity(tris.len());
        for (t, r) in tris.iter().zip(&roots) {
            if *r == best {
                kept_tris.push(*t);
            } else {
                report.component_triangles += 1;
                for &v in t {
                    in_dropped[v as usize] = true;
                }
            }
        }
        tris = kept_tris;
        let mut used = vec![false; n];
        for t in &tris {
            for &v in t {
                used[v as usize] = true;
            }
        }
        report.component_vertices = (0..n).filter(|&v| in_dropped[v] && !used[v]).count() as u32;
    }

    // 5. Unreferenced vertices; build the map, keeping relative order.
    let mut used = vec![false; n];
    for t in &tris {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let mut new_index = vec![u32::MAX; n];
    let mut kept = Vec::new();
    for v in 0..n {
        if used[v] {
            new_index[v] = kept.len() as u32;
            kept.push(v as u32);
        }
    }
    let removed = (n - kept.len()) as u32;
    report.unreferenced_vertices =
        removed - report.duplicate_vertices.min(removed) - report.component_vertices.min(removed);
    let positions = kept.iter().map(|&v| mesh.positions[v as usize]).collect();
    let colors = mesh
        .colors
        .as_ref()
        .map(|c| kept.iter().map(|&v| c[v as usize]).collect());
    let triangles = tris
        .iter()
        .map(|t| t.map(|v| new_index[v as usize]))
        .collect();
    Cleaned {
        mesh: Mesh {
            positions,
            triangles,
            colors,
        },
        kept,
        report,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two triangles forming a square, then: a duplicate of vertex 1, a
    /// triangle using it (a duplicate triangle after merging), a degenerate
    /// triangle, an isolated vertex and a separate small triangle.
    fn messy() -> Mesh {
        Mesh::new(
            vec![
                [0., 0., 0.], // 0
                [1., 0., 0.], // 1
                [1., 1., 0.], // 2
                [0., 1., 0.], // 3
                [1., 0., 0.], // 4 = duplicate of 1
                [5., 5., 5.], // 5 isolated
                [9., 0., 0.], // 6 small component
                [9., 1., 0.], // 7
                [9., 0., 1.], // 8
                [2., 0., 0.], // 9 collinear with 0 and 1
            ],
            vec![
                [0, 1, 2],
                [0, 2, 3],
                [2, 0, 4], // same as [0,1,2] after merging
                [0, 1, 9], // zero area
                [1, 1, 3], // repeated vertex
                [6, 7, 8],
            ],
        )
    }

    #[test]
    fn clean_counts_every_repair_and_keeps_order() {
        let c = clean(&messy(), KeepComponents::Largest);
        assert_eq!(c.mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(c.kept, vec![0, 1, 2, 3]);
        let r = c.report;
        assert_eq!(r.duplicate_vertices, 1);
        assert_eq!(r.degenerate_triangles, 2);
        assert_eq!(r.duplicate_triangles, 1);
        assert_eq!(r.component_triangles, 1);
        assert_eq!(r.component_vertices, 3);
        // 10 in, 4 out: 1 duplicate + 3 in the small component + 2 (5 and 9).
        assert_eq!(r.unreferenced_vertices, 2);
    }

    #[test]
    fn keep_all_components() {
        let c = clean(&messy(), KeepComponents::All);
        assert_eq!(c.mesh.triangles.len(), 3);
        assert_eq!(c.kept, vec![0, 1, 2, 3, 6, 7, 8]);
    }

    #[test]
    fn a_clean_mesh_is_unchanged() {
        let m = Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]],
            vec![[0, 1, 2]],
        );
        let c = clean(&m, KeepComponents::Largest);
        assert_eq!(c.mesh, m);
        assert_eq!(c.report, CleanReport::default());
    }
}
