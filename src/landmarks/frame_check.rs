//! The frame check after the expert rules: is the face upright in the
//! declared frame, or turned by a quarter or half turn about the front
//! axis (a wrong `up`)?
//!
//! The face check before landmarking ([`super::face_check`]) finds the
//! nose-like peak toward the declared front, but a face upside down or on
//! its side in the declared frame has one too. The expert rules are a
//! better judge: they search each landmark where an upright face has it
//! (the nasion above the nose tip, the mouth below) and on a turned face
//! find fewer, or find points that do not look like a face. So the rules
//! run again on the face turned by 90, 180 and 270 degrees about the front
//! axis (positions, normals and principal directions turned; curvatures
//! and heat-kernel signatures do not change with a rotation), and the
//! declared frame is refused when a turned copy yields landmarks that fit
//! an average face ([`template`], by the best similarity, [`misfit`],
//! over the 7 face landmarks: the neck's vary with how much neck a scan
//! has) [`MAX_MISFIT_RATIO`] times better, and as closely as an upright
//! face does ([`TURNED_MAX_MISFIT`]). A face whose rules find all 7
//! fitting the average face within [`UPRIGHT_MISFIT`] is not turned.
//!
//! A first version also refused a frame when a turned copy found 2 more
//! landmarks; on held-out MeshMonk faces whose rules find only 4 of 7
//! upright (SIMPOP 17 and 24) that refused good faces, so it was dropped.
//!
//! What it cannot see: a face back to front (the face check's peak test
//! and the registration's gates catch those measured), a turn that is not
//! a quarter turn, and a face upside down whose rules find a face-like set
//! of landmarks, and a turned face whose rules read it too poorly upright
//! to fit the average face within [`TURNED_MAX_MISFIT`]: on the Surrey,
//! MeshMonk and real scans here most turned faces pass. Measured on every face and turned face:
//! `docs/face-check.md`. It costs three more runs of the rules per face.

use super::expert::{self, ExpertParams, ExpertResult};
use crate::error::Result;
use crate::geometry::features::VertexFeatures;
use crate::landmarks::{LandmarkName, Landmarks};
use crate::mesh::{self, Mesh};

/// The expert landmarks that are not the neck's: nose tip, nasion,
/// forehead top, subnasal, mouth corners, chin.
pub const FACE_LANDMARKS: usize = 7;

/// Whether `n` is one of the neck's landmarks.
fn is_neck(n: LandmarkName) -> bool {
    matches!(
        n,
        LandmarkName::CervicalRight | LandmarkName::CervicalLeft | LandmarkName::CervicalCenter
    )
}

/// How many of [`FACE_LANDMARKS`] `l` holds.
pub fn face_count(l: &Landmarks) -> usize {
    l.0.keys().filter(|n| !is_neck(**n)).count()
}

/// How many times better a turned face's landmarks must fit the
/// [`template`] than the declared frame's for the declared frame to be
/// refused (chosen on the demo's synthetic faces: upright 0.02 to 0.08,
/// upside down 0.18 to 0.30, on their side 0.44 to 0.50, so a ratio of 2
/// or more; 1.5 leaves room for scans unlike them; see docs/face-check.md
/// for the held-out faces).
pub const MAX_MISFIT_RATIO: f64 = 1.5;

/// The largest misfit of a turned copy that can refuse the declared frame:
/// the turned copy must fit the average face as an upright face does
/// (chosen on the demo's synthetic faces, between their upright misfits,
/// 0.02 to 0.08, and their turned ones, 0.18 and more). Without it a real
/// scan whose rules misplace landmarks upright was refused (DemoFace_10K
/// with the Surrey recipe's expert thresholds: 0.50 upright, 0.25 upside
/// down).
pub const TURNED_MAX_MISFIT: f64 = 0.13;

/// A declared frame whose rules find all 7 face landmarks fitting the
/// [`template`] this closely stands without turning the face (the demo's
/// upright faces: 0.02 to 0.08; turned: 0.18 and more). This only saves
/// the three turned runs on scans the rules read well.
pub const UPRIGHT_MISFIT: f64 = 0.1;

/// Turns `p` by `quarters` quarter turns about the canonical front axis
/// (+y), +x toward +z first.
fn turn(p: [f64; 3], quarters: u8) -> [f64; 3] {
    let [x, y, z] = p;
    match quarters % 4 {
        0 => [x, y, z],
        1 => [-z, y, x],
        2 => [-x, y, -z],
        _ => [z, y, -x],
    }
}

/// `mesh` and its `features` turned by `quarters` quarter turns about the
/// front axis through the vertex centroid (positions, normals and
/// principal directions; the scalar features are unchanged).
pub fn turned(mesh: &Mesh, features: &VertexFeatures, quarters: u8) -> (Mesh, VertexFeatures) {
    let mut m = mesh.clone();
    let mut f = features.clone();
    turn_into(mesh, features, quarters, &mut m, &mut f);
    (m, f)
}

/// Writes `mesh` and `features` turned by `quarters` into `m` and `f`,
/// copies of them made once: only the positions, normals and principal
/// directions are rewritten, so the turns share one copy of the rest (the
/// heat-kernel signatures are the largest part).
fn turn_into(
    mesh: &Mesh,
    features: &VertexFeatures,
    quarters: u8,
    m: &mut Mesh,
    f: &mut VertexFeatures,
) {
    let n = mesh.positions.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in &mesh.positions {
        for k in 0..3 {
            c[k] += p[k] / n;
        }
    }
    for (out, p) in m.positions.iter_mut().zip(&mesh.positions) {
        let q = turn([p[0] - c[0], p[1] - c[1], p[2] - c[2]], quarters);
        *out = [q[0] + c[0], q[1] + c[1], q[2] + c[2]];
    }
    for (out, v) in [
        (&mut f.normals, &features.normals),
        (&mut f.dir1, &features.dir1),
        (&mut f.dir2, &features.dir2),
    ] {
        for (o, v) in out.iter_mut().zip(v) {
            *o = turn(*v, quarters);
        }
    }
}

/// The landmarks of the average face the rules' landmarks are compared
/// with: the synthetic generator's mean identity (canonical frame, mm).
pub fn template() -> Landmarks {
    crate::synth::face::landmarks(&crate::synth::face::Identity::mean())
}

/// How far `found` is from a similarity transform of `template`: the RMS
/// residual of the best similarity over their shared landmarks, divided by
/// the RMS spread of `found` about its centroid (scale free; 0 is a
/// perfect fit). None with fewer than 5 shared landmarks.
pub fn misfit(found: &Landmarks, template: &Landmarks) -> Option<f64> {
    // The neck points vary most between scans (how much neck a scan has),
    // so they are left out of the fit.
    let mut names = template.shared_names(found);
    names.retain(|n| !is_neck(*n));
    if names.len() < 5 {
        return None;
    }
    let src: Vec<[f64; 3]> = names.iter().filter_map(|n| template.get(*n)).collect();
    let dst: Vec<[f64; 3]> = names.iter().filter_map(|n| found.get(*n)).collect();
    let t = crate::geometry::tps::umeyama(&src, &dst, None).ok()?;
    let n = dst.len() as f64;
    let mut c = [0.0; 3];
    for q in &dst {
        for k in 0..3 {
            c[k] += q[k] / n;
        }
    }
    let spread = (dst.iter().map(|q| mesh::dist(*q, c).powi(2)).sum::<f64>() / n).sqrt();
    let res = (src
        .iter()
        .zip(&dst)
        .map(|(p, q)| mesh::dist(crate::geometry::tps::apply_linear(&t, *p), *q).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    (spread > 0.0).then(|| res / spread)
}

/// How many face landmarks ([`face_count`]) the rules find on the face
/// turned by 0, 1, 2 and 3 quarter turns about the front axis, and their
/// [`misfit`] to the [`template`] (for measurements; the check itself
/// runs only what it needs).
pub fn counts(
    mesh: &Mesh,
    features: &VertexFeatures,
    mm_per_unit: f64,
    params: &ExpertParams,
) -> Result<[(usize, Option<f64>); 4]> {
    let t = template();
    let mut out = [(0, None); 4];
    let (mut m, mut f) = (mesh.clone(), features.clone());
    for (q, o) in out.iter_mut().enumerate() {
        turn_into(mesh, features, q as u8, &mut m, &mut f);
        let l = expert::expert_landmarks(&m, &f, mm_per_unit, params)?.landmarks;
        *o = (face_count(&l), misfit(&l, &t));
    }
    Ok(out)
}

/// The check: `declared` is what the rules found in the declared frame.
/// Returns the problem when the face turned by a quarter or half turn
/// yields landmarks that fit the [`template`] [`MAX_MISFIT_RATIO`] times
/// better, and within [`TURNED_MAX_MISFIT`]; None when the declared frame
/// stands, or cannot be judged (fewer than 5 face landmarks found:
/// [`misfit`] needs 5).
pub fn check(
    mesh: &Mesh,
    features: &VertexFeatures,
    mm_per_unit: f64,
    params: &ExpertParams,
    declared: &ExpertResult,
) -> Option<String> {
    let t = template();
    let found = face_count(&declared.landmarks);
    let fit = misfit(&declared.landmarks, &t)?;
    if found == FACE_LANDMARKS && fit < UPRIGHT_MISFIT {
        return None;
    }
    let mut better: Option<(f64, u8)> = None;
    let (mut m, mut f) = (mesh.clone(), features.clone());
    for q in 1..4u8 {
        turn_into(mesh, features, q, &mut m, &mut f);
        let Ok(r) = expert::expert_landmarks(&m, &f, mm_per_unit, params) else {
            continue;
        };
        if let Some(fq) = misfit(&r.landmarks, &t) {
            if fq <= TURNED_MAX_MISFIT
                && fit > MAX_MISFIT_RATIO * fq
                && better.is_none_or(|b| fq < b.0)
            {
                better = Some((fq, q));
            }
        }
    }
    better.map(|(fq, q)| {
        let how = match q {
            2 => "upside down (turned 180 degrees about the front axis)".to_string(),
            q => format!(
                "on its side (turned {} degrees about the front axis)",
                90 * (4 - q as u32)
            ),
        };
        format!(
            "the face looks {how} in the declared frame: the expert rules' landmarks misfit an average face by {fit:.2} as declared and by {fq:.2} turned back (RMS residual of the best similarity over the landmarks' spread); check input.up and input.front (--up, --front), or set landmarks.expert.frame_check = false (--no-face-check)"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_quarter_turns_are_the_identity_and_two_a_half_turn() {
        let p = [1.0, 2.0, 3.0];
        let mut q = p;
        for _ in 0..4 {
            q = turn(q, 1);
        }
        assert_eq!(q, p);
        assert_eq!(turn(turn(p, 1), 1), turn(p, 2));
        assert_eq!(turn(p, 2), [-1.0, 2.0, -3.0]);
        // A quarter turn takes up (+z) to -x (the subject's left) and
        // keeps the front axis.
        assert_eq!(turn([0.0, 0.0, 1.0], 1), [-1.0, 0.0, 0.0]);
        assert_eq!(turn([0.0, 1.0, 0.0], 1), [0.0, 1.0, 0.0]);
    }
}
