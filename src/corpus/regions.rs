//! Face regions of the reference: one label per reference vertex (nose,
//! eyes, mouth, cheeks, forehead, chin, other), defined once from the
//! reference's landmarks and written to the corpus as `regions.parquet`.
//! The scorer (`build-corpus score`) reports its errors per region with
//! them, and the release draws them (`figures/regions.png`).
//!
//! The rules work in the canonical frame (+z up, +x to the subject's right,
//! +y toward the viewer) and in units of the inner-eye-corner distance `e`
//! (about 32 mm on an adult), so they do not depend on the reference's
//! size or density. A vertex takes the first region whose rule it meets, in
//! the order of [`REGIONS`]:
//!
//! - **eyes**: inside an ellipse about each eye's centre (the mean of its
//!   two corners), half as wide as the corners are apart plus `e/4`, and
//!   `0.45 e` high;
//! - **nose**: within `max(1.25 × half the alar width, 0.6 e)` of the
//!   midline, between `0.1 e` below the subnasal and the nasion;
//! - **mouth**: within half the mouth-corner distance plus `e/4` of the
//!   midline, between halfway from the mouth corners to the pogonion and
//!   `0.1 e` below the subnasal;
//! - **chin**: within half the mouth-corner distance plus `0.4 e` of the
//!   midline, from there down to `0.5 e` below the pogonion;
//! - **forehead**: from the nasion (or `0.45 e` above the eye line, when
//!   that is lower) up to the forehead's top, within half the outer eye
//!   corners' distance plus `0.3 e` of the midline (the brows included);
//! - **cheeks**: within half the outer eye corners' distance plus `0.5 e`
//!   of the midline, between `0.5 e` below the mouth corners and the eye
//!   line;
//! - **other**: the rest (sides of the head, ears, neck, below the chin),
//!   and everything more than `0.6 e` behind the rearmost of the eye
//!   corners, mouth corners and nose tip (the rules above are drawn on the
//!   frontal plane; this keeps the back of the head out of them).
//!
//! The inner eye corners, the nose tip and the mouth corners are required
//! (registration needs them too). A missing outer eye corner is put at
//! 2.8 times the inner one's distance from the midline (adult biocular to
//! intercanthal width), a missing nasion `0.3 e` above the eye line, a
//! missing subnasal `0.5 e` below the nose tip, missing alae `0.6 e` either
//! side of it, a missing pogonion `1.1 e` below the mouth corners, a
//! missing forehead top `2.1 e` above the eye line.

use crate::anatomy::{LandmarkName as L, Landmarks};
use crate::error::{Error, Result};

/// The region names, in the order their rules are tried.
pub const REGIONS: [&str; 7] = [
    "eyes", "nose", "mouth", "chin", "forehead", "cheeks", "other",
];

/// The index in [`REGIONS`] of `name`.
pub fn index(name: &str) -> Option<usize> {
    REGIONS.iter().position(|r| *r == name)
}

/// The landmarks the rules cannot do without.
pub const REQUIRED: [L; 5] = [
    L::EndocanthionRight,
    L::EndocanthionLeft,
    L::Pronasal,
    L::CheilionRight,
    L::CheilionLeft,
];

/// One region index (into [`REGIONS`]) per vertex of `positions`, from the
/// landmarks `lm` of the same face (canonical frame, mm). Fails, naming
/// them, when a landmark of [`REQUIRED`] is missing or the inner eye
/// corners coincide.
pub fn label(positions: &[[f64; 3]], lm: &Landmarks) -> Result<Vec<u8>> {
    let missing: Vec<&str> = REQUIRED
        .iter()
        .filter(|n| lm.get(**n).is_none())
        .map(|n| n.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(Error::input(
            "reference landmarks",
            format!(
                "face regions need {}; add them to the reference's landmark file",
                missing.join(", ")
            ),
        ));
    }
    let g = |n: L| lm.get(n).unwrap_or([f64::NAN; 3]);
    let (en_r, en_l, prn) = (
        g(L::EndocanthionRight),
        g(L::EndocanthionLeft),
        g(L::Pronasal),
    );
    let (ch_r, ch_l) = (g(L::CheilionRight), g(L::CheilionLeft));
    let e = ((en_r[0] - en_l[0]).powi(2) + (en_r[2] - en_l[2]).powi(2)).sqrt();
    if !(e > 1e-6) || !e.is_finite() {
        return Err(Error::input(
            "reference landmarks",
            "the inner eye corners coincide across the face; check the reference's landmark file",
        ));
    }
    let mid = (en_r[0] + en_l[0]) / 2.0;
    let outer = |given: Option<[f64; 3]>, inner: [f64; 3]| {
        given.unwrap_or([mid + 2.8 * (inner[0] - mid), inner[1], inner[2]])
    };
    let ex_r = outer(lm.get(L::ExocanthionRight), en_r);
    let ex_l = outer(lm.get(L::ExocanthionLeft), en_l);
    let z_eye = (en_r[2] + en_l[2] + ex_r[2] + ex_l[2]) / 4.0;
    let z_nasion = lm.get(L::Nasion).map_or(z_eye + 0.3 * e, |p| p[2]);
    let z_sub = lm.get(L::Subnasal).map_or(prn[2] - 0.5 * e, |p| p[2]);
    let alar = match (lm.get(L::AlareRight), lm.get(L::AlareLeft)) {
        (Some(r), Some(l)) => (r[0] - l[0]).abs() / 2.0,
        _ => 0.6 * e,
    };
    let z_mouth = (ch_r[2] + ch_l[2]) / 2.0;
    let z_chin = lm.get(L::Pogonion).map_or(z_mouth - 1.1 * e, |p| p[2]);
    let z_lip_chin = (z_mouth + z_chin) / 2.0;
    let half_mouth = (ch_r[0] - ch_l[0]).abs() / 2.0;
    let half_eyes = (ex_r[0] - ex_l[0]).abs() / 2.0;
    let eyes: Vec<([f64; 2], f64)> = [(en_r, ex_r), (en_l, ex_l)]
        .iter()
        .map(|(a, b)| {
            let c = [(a[0] + b[0]) / 2.0, (a[2] + b[2]) / 2.0];
            (c, (a[0] - b[0]).abs() / 2.0 + 0.25 * e)
        })
        .collect();
    let eye_b = 0.45 * e;
    // Nothing farther back than the rearmost of these points by 0.6 e is
    // face: the rules above are drawn on the frontal plane, and this keeps
    // the back of the head, the ears and the neck out of them.
    let y_back = [en_r, en_l, ex_r, ex_l, ch_r, ch_l, prn]
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        - 0.6 * e;
    let z_top = lm.get(L::ForeheadTop).map_or(z_eye + 2.1 * e, |p| p[2]);
    let nose_w = (1.25 * alar).max(0.6 * e);
    Ok(positions
        .iter()
        .map(|p| {
            let (x, z) = (p[0], p[2]);
            let dx = (x - mid).abs();
            let in_eye = eyes
                .iter()
                .any(|(c, a)| ((x - c[0]) / a).powi(2) + ((z - c[1]) / eye_b).powi(2) <= 1.0);
            let region = if p[1] < y_back {
                6
            } else if in_eye {
                0
            } else if dx <= nose_w && z >= z_sub - 0.1 * e && z <= z_nasion {
                1
            } else if dx <= half_mouth + 0.25 * e && z >= z_lip_chin && z < z_sub - 0.1 * e {
                2
            } else if dx <= half_mouth + 0.4 * e && z < z_lip_chin && z >= z_chin - 0.5 * e {
                3
            } else if dx <= half_eyes + 0.3 * e && z > z_nasion.min(z_eye + eye_b) && z <= z_top {
                4
            } else if dx <= half_eyes + 0.5 * e && z >= z_mouth - 0.5 * e && z <= z_eye {
                5
            } else {
                6
            };
            region as u8
        })
        .collect())
}

/// How many vertices each region has, in the order of [`REGIONS`].
pub fn counts(labels: &[u8]) -> [usize; 7] {
    let mut c = [0; 7];
    for &l in labels {
        c[(l as usize).min(6)] += 1;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn face_landmarks() -> Landmarks {
        let mut lm = Landmarks::new();
        for (n, p) in [
            (L::EndocanthionRight, [16.0, 0.0, 0.0]),
            (L::EndocanthionLeft, [-16.0, 0.0, 0.0]),
            (L::ExocanthionRight, [45.0, -10.0, 0.0]),
            (L::ExocanthionLeft, [-45.0, -10.0, 0.0]),
            (L::Nasion, [0.0, 5.0, 10.0]),
            (L::Pronasal, [0.0, 30.0, -35.0]),
            (L::Subnasal, [0.0, 15.0, -50.0]),
            (L::AlareRight, [17.0, 5.0, -45.0]),
            (L::AlareLeft, [-17.0, 5.0, -45.0]),
            (L::CheilionRight, [25.0, 0.0, -70.0]),
            (L::CheilionLeft, [-25.0, 0.0, -70.0]),
            (L::Pogonion, [0.0, 5.0, -105.0]),
        ] {
            lm.insert(n, p);
        }
        lm
    }

    fn at(x: f64, z: f64) -> [f64; 3] {
        [x, 0.0, z]
    }

    #[test]
    fn points_of_a_face_fall_in_their_region() {
        let lm = face_landmarks();
        let pts = [
            (at(30.0, 0.0), "eyes"),
            (at(-30.0, 2.0), "eyes"),
            (at(0.0, -30.0), "nose"),
            (at(0.0, 0.0), "nose"),
            (at(0.0, -60.0), "mouth"),
            (at(20.0, -72.0), "mouth"),
            (at(0.0, -100.0), "chin"),
            (at(0.0, 40.0), "forehead"),
            (at(0.0, 12.0), "forehead"),
            (at(52.0, 12.0), "forehead"),
            (at(45.0, -40.0), "cheeks"),
            (at(-50.0, -20.0), "cheeks"),
            (at(100.0, 0.0), "other"),
            (at(0.0, -150.0), "other"),
            ([30.0, -40.0, 0.0], "other"),
            (at(0.0, 90.0), "other"),
        ];
        let labels = label(&pts.map(|p| p.0), &lm).unwrap();
        for ((p, want), got) in pts.iter().zip(&labels) {
            assert_eq!(REGIONS[*got as usize], *want, "{p:?}");
        }
    }

    #[test]
    fn the_rules_scale_with_the_face() {
        let lm = face_landmarks();
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|i| {
                at(
                    -80.0 + (i % 20) as f64 * 8.0,
                    -140.0 + (i / 20) as f64 * 10.0,
                )
            })
            .collect();
        let a = label(&pts, &lm).unwrap();
        let big = lm.map(|p| p.map(|c| c * 1.5));
        let pts_big: Vec<[f64; 3]> = pts.iter().map(|p| p.map(|c| c * 1.5)).collect();
        assert_eq!(label(&pts_big, &big).unwrap(), a);
        assert!(counts(&a).iter().all(|&c| c > 0), "{:?}", counts(&a));
    }

    #[test]
    fn derived_landmarks_stand_in_for_missing_ones() {
        let mut lm = Landmarks::new();
        for n in REQUIRED {
            lm.insert(n, face_landmarks().get(n).unwrap());
        }
        let labels = label(&[at(30.0, 0.0), at(0.0, -20.0), at(0.0, -100.0)], &lm).unwrap();
        assert_eq!(labels, vec![0, 1, 3]);
    }

    #[test]
    fn a_missing_required_landmark_is_named() {
        let mut lm = face_landmarks();
        lm.0.remove(&L::CheilionLeft);
        let e = label(&[at(0.0, 0.0)], &lm).unwrap_err().to_string();
        assert!(e.contains("cheilion_left"), "{e}");
        let mut lm = face_landmarks();
        lm.insert(L::EndocanthionLeft, [16.0, 3.0, 0.0]);
        let e = label(&[at(0.0, 0.0)], &lm).unwrap_err().to_string();
        assert!(e.contains("coincide"), "{e}");
    }
}
