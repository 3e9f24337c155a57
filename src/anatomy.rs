//! The 16 facial landmarks by name, and a set of named positions.
//!
//! This is the vocabulary every floor of the crate shares: the readers
//! ([`crate::io::landmarks`]), the generators ([`crate::synth`]), the
//! detectors ([`crate::landmarks`], which re-exports both types) and the
//! registration. It holds names and positions only, nothing that looks at a
//! mesh, so that it can sit under all of them. Names follow `DESIGN.md`:
//! right and left are the subject's; endo is the inner eye corner, exo the
//! outer.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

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

#[cfg(test)]
mod tests {
    use super::*;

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
