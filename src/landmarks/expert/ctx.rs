//! What every rule reads: the face, its features and settings, its
//! unit-height frame and the surface to snap to ([`Ctx`]), the mouth's box,
//! and the ranking every rule uses (ties broken by vertex index).

use super::params::ExpertParams;
use crate::geometry::features::VertexFeatures;
use crate::geometry::spatial::SurfaceScan;
use crate::mesh::Mesh;

/// The first `k` vertex indices by `key` descending, ties by index; NaN
/// and infinite keys are left out ([`first_k`](crate::landmarks::first_k): linear time for a
/// few of many; the result is the first `k` of the full sort).
pub(super) fn rank_desc(cands: &[usize], k: usize, key: impl Fn(usize) -> f64) -> Vec<usize> {
    let v: Vec<(f64, usize)> = cands
        .iter()
        .map(|&i| (key(i), i))
        .filter(|(k, _)| k.is_finite())
        .collect();
    crate::landmarks::first_k(v, k, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)))
        .into_iter()
        .map(|(_, i)| i)
        .collect()
}

/// The state shared by the rules of one face.
pub(super) struct Ctx<'a> {
    pub(super) mesh: &'a Mesh,
    pub(super) f: &'a VertexFeatures,
    pub(super) h: f64,
    pub(super) p: &'a ExpertParams,
    /// Positions in the unit-height frame.
    pub(super) q: Vec<[f64; 3]>,
    /// Far enough from the boundary for the HKS rules.
    pub(super) interior: Vec<bool>,
    pub(super) adj: crate::mesh::Adjacency,
    pub(super) index: SurfaceScan<'a>,
    pub(super) lo: [f64; 3],
    pub(super) hi: [f64; 3],
}

impl Ctx<'_> {
    /// Vertices satisfying `pred` (on unit-height positions).
    pub(super) fn select(&self, pred: impl Fn(usize, [f64; 3]) -> bool) -> Vec<usize> {
        (0..self.q.len()).filter(|&i| pred(i, self.q[i])).collect()
    }

    /// The mean of `verts` (mm) snapped to the surface.
    pub(super) fn snap_mean(&self, verts: &[usize]) -> [f64; 3] {
        let mut m = [0.0; 3];
        for &v in verts {
            m = crate::mesh::add(m, self.mesh.positions[v]);
        }
        let m = crate::mesh::scale(m, 1.0 / verts.len() as f64);
        self.index.snap(m)
    }

    /// First-step HKS, when computed.
    pub(super) fn hks0(&self, v: usize) -> Option<f64> {
        self.f.hks.as_ref().map(|h| h.value(v, 0))
    }

    /// Unit-height version of a mm point.
    pub(super) fn unit(&self, p: [f64; 3]) -> [f64; 3] {
        crate::mesh::scale(p, 1.0 / self.h)
    }

    /// Edge-connected components of the vertex set `verts`.
    pub(super) fn components(&self, verts: &[usize]) -> Vec<Vec<usize>> {
        let n = self.q.len();
        let mut inset = vec![false; n];
        for &v in verts {
            inset[v] = true;
        }
        let mut seen = vec![false; n];
        let mut out = Vec::new();
        for &s in verts {
            if seen[s] {
                continue;
            }
            seen[s] = true;
            let mut comp = vec![s];
            let mut k = 0;
            while k < comp.len() {
                let v = comp[k];
                k += 1;
                for &w in self.adj.neighbours(v) {
                    let w = w as usize;
                    if inset[w] && !seen[w] {
                        seen[w] = true;
                        comp.push(w);
                    }
                }
            }
            comp.sort_unstable();
            out.push(comp);
        }
        out
    }
}

/// The lip (or slit) box in the unit-height frame: x and z ranges.
#[derive(Debug, Clone, Copy)]
pub(super) struct MouthBox {
    pub(super) x: [f64; 2],
    pub(super) z: [f64; 2],
}
