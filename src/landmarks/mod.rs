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

use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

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

/// One of the 16 landmark names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkName {
    /// Top of the forehead.
    ForeheadTop,
    /// Nose bridge.
    Nasion,
    /// Nose tip.
    Pronasal,
    /// Below the nose, where the septum meets the upper lip.
    Subnasal,
    /// Right mouth corner.
    CheilionRight,
    /// Left mouth corner.
    CheilionLeft,
    /// Most anterior point of the chin.
    Pogonion,
    /// Right neck point.
    CervicalRight,
    /// Left neck point.
    CervicalLeft,
    /// Central neck point.
    CervicalCenter,
    /// Right eye, outer corner.
    ExocanthionRight,
    /// Right eye, inner corner.
    EndocanthionRight,
    /// Left eye, inner corner.
    EndocanthionLeft,
    /// Left eye, outer corner.
    ExocanthionLeft,
    /// Right nostril (alar base).
    AlareRight,
    /// Left nostril (alar base).
    AlareLeft,
}

impl LandmarkName {
    /// All 16 names, in the order of `DESIGN.md`.
    pub const ALL: [LandmarkName; 16] = [
        LandmarkName::ForeheadTop,
        LandmarkName::Nasion,
        LandmarkName::Pronasal,
        LandmarkName::Subnasal,
        LandmarkName::CheilionRight,
        LandmarkName::CheilionLeft,
        LandmarkName::Pogonion,
        LandmarkName::CervicalRight,
        LandmarkName::CervicalLeft,
        LandmarkName::CervicalCenter,
        LandmarkName::ExocanthionRight,
        LandmarkName::EndocanthionRight,
        LandmarkName::EndocanthionLeft,
        LandmarkName::ExocanthionLeft,
        LandmarkName::AlareRight,
        LandmarkName::AlareLeft,
    ];

    /// The snake_case name used in files.
    pub fn as_str(self) -> &'static str {
        match self {
            LandmarkName::ForeheadTop => "forehead_top",
            LandmarkName::Nasion => "nasion",
            LandmarkName::Pronasal => "pronasal",
            LandmarkName::Subnasal => "subnasal",
            LandmarkName::CheilionRight => "cheilion_right",
            LandmarkName::CheilionLeft => "cheilion_left",
            LandmarkName::Pogonion => "pogonion",
            LandmarkName::CervicalRight => "cervical_right",
            LandmarkName::CervicalLeft => "cervical_left",
            LandmarkName::CervicalCenter => "cervical_center",
            LandmarkName::ExocanthionRight => "exocanthion_right",
            LandmarkName::EndocanthionRight => "endocanthion_right",
            LandmarkName::EndocanthionLeft => "endocanthion_left",
            LandmarkName::ExocanthionLeft => "exocanthion_left",
            LandmarkName::AlareRight => "alare_right",
            LandmarkName::AlareLeft => "alare_left",
        }
    }

    /// The landmark on the other side of the face (right and left
    /// swapped); a midline landmark is its own mirror.
    pub fn mirror(self) -> LandmarkName {
        use LandmarkName::*;
        match self {
            CheilionRight => CheilionLeft,
            CheilionLeft => CheilionRight,
            CervicalRight => CervicalLeft,
            CervicalLeft => CervicalRight,
            ExocanthionRight => ExocanthionLeft,
            ExocanthionLeft => ExocanthionRight,
            EndocanthionRight => EndocanthionLeft,
            EndocanthionLeft => EndocanthionRight,
            AlareRight => AlareLeft,
            AlareLeft => AlareRight,
            n => n,
        }
    }

    /// The list of valid names, comma-separated, for error messages.
    pub fn all_names() -> String {
        LandmarkName::ALL
            .iter()
            .map(|n| n.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl fmt::Display for LandmarkName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for LandmarkName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        LandmarkName::ALL
            .iter()
            .copied()
            .find(|n| n.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "unknown landmark `{s}`; the known names are {}",
                    LandmarkName::all_names()
                )
            })
    }
}

/// A set of named landmark positions (any subset of the 16).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Landmarks(pub BTreeMap<LandmarkName, [f64; 3]>);

impl Landmarks {
    /// An empty set.
    pub fn new() -> Self {
        Landmarks(BTreeMap::new())
    }

    /// The position of `name`, if present.
    pub fn get(&self, name: LandmarkName) -> Option<[f64; 3]> {
        self.0.get(&name).copied()
    }

    /// Sets the position of `name`.
    pub fn insert(&mut self, name: LandmarkName, p: [f64; 3]) {
        self.0.insert(name, p);
    }

    /// The number of landmarks.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The names present in both sets, in canonical order.
    pub fn shared_names(&self, other: &Landmarks) -> Vec<LandmarkName> {
        self.0
            .keys()
            .filter(|k| other.0.contains_key(k))
            .copied()
            .collect()
    }

    /// Applies `f` to every position.
    pub fn map(&self, mut f: impl FnMut([f64; 3]) -> [f64; 3]) -> Landmarks {
        Landmarks(self.0.iter().map(|(k, v)| (*k, f(*v))).collect())
    }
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

    #[test]
    fn names_round_trip() {
        for n in LandmarkName::ALL {
            assert_eq!(n.as_str().parse::<LandmarkName>().unwrap(), n);
        }
        assert!("nose"
            .parse::<LandmarkName>()
            .unwrap_err()
            .contains("pronasal"));
    }
}
