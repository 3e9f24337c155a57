//! The 16 facial landmarks of the thesis and landmark sets.
//!
//! Names follow `DESIGN.md`: right and left are the subject's; endo is the
//! inner eye corner, exo the outer. The first 10 come from expert rules
//! (thesis 3.2.3), the eye corners and nostrils from classifiers (thesis
//! 4.2). A [`Landmarks`] set may hold any subset of them; registration uses
//! the names that the reference and the scan share.

pub mod detect;
pub mod eval;
pub mod expert;
pub mod face_check;
pub mod frame_check;
pub mod pose;
pub mod shape;
pub mod trained;

use std::cmp::Ordering;

pub use crate::anatomy::{LandmarkName, Landmarks};

/// The detected landmarks the registration uses by default: all but the
/// neck sides, whose expert rule (first-step HKS beside the neck) lands
/// about 25 mm from the ground truth on the synthetic faces; with them
/// the demo corpus's correspondence error triples (see docs/landmarks.md).
pub fn default_registration_landmarks() -> Vec<LandmarkName> {
    LandmarkName::ALL
        .into_iter()
        .filter(|n| !matches!(n, LandmarkName::CervicalRight | LandmarkName::CervicalLeft))
        .collect()
}

/// A landmark anchored on a mesh surface: the vertices of the triangle it
/// lies on and its barycentric coordinates there. On any mesh of the same
/// topology (a registered face, a face of a shape model) the anchor gives
/// the corresponding point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// The landmark.
    pub name: LandmarkName,
    /// The triangle's vertex indices.
    pub triangle: [u32; 3],
    /// Barycentric coordinates in that triangle.
    pub bary: [f64; 3],
}

impl Anchor {
    /// The anchored point on `positions` (same topology as the anchoring mesh).
    pub fn position(&self, positions: &[[f64; 3]]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (v, b) in self.triangle.iter().zip(self.bary) {
            p = crate::mesh::add(p, crate::mesh::scale(positions[*v as usize], b));
        }
        p
    }
}

/// Anchors every landmark of `lm` at its closest point on `mesh`.
pub fn anchor(lm: &Landmarks, mesh: &crate::mesh::Mesh) -> crate::Result<Vec<Anchor>> {
    let idx = crate::geometry::spatial::SurfaceIndex::new(mesh)?;
    Ok(lm
        .0
        .iter()
        .map(|(n, p)| {
            let h = idx.closest(*p);
            Anchor {
                name: *n,
                triangle: idx.triangles()[h.triangle as usize],
                bary: h.bary,
            }
        })
        .collect())
}

/// Carries `lm`, given on `from`, to `to` (a mesh with the same topology).
pub fn transfer(
    lm: &Landmarks,
    from: &crate::mesh::Mesh,
    to: &crate::mesh::Mesh,
) -> crate::Result<Landmarks> {
    Ok(Landmarks(
        anchor(lm, from)?
            .iter()
            .map(|a| (a.name, a.position(&to.positions)))
            .collect(),
    ))
}

/// The first `k` items of `v` in the total order `cmp`, sorted: a partial
/// selection first, so that picking a few of many costs linear time. The
/// rankings of the expert rules and the trained detector's clusters use it.
pub(crate) fn first_k<T>(mut v: Vec<T>, k: usize, cmp: impl Fn(&T, &T) -> Ordering) -> Vec<T> {
    if k == 0 {
        return Vec::new();
    }
    if k < v.len() {
        v.select_nth_unstable_by(k - 1, &cmp);
        v.truncate(k);
    }
    v.sort_by(cmp);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_k_is_the_prefix_of_the_full_sort() {
        let v: Vec<(u32, u32)> = (0..50).map(|i| ((i * 37) % 11, i)).collect();
        let mut all = v.clone();
        all.sort();
        for k in [0, 1, 7, 49, 50, 80] {
            assert_eq!(first_k(v.clone(), k, |a, b| a.cmp(b)), all[..k.min(50)]);
        }
    }
}
