//! The face's pose in its declared frame, before the expert rules.
//!
//! The rules (thesis 3.2.3) search each landmark along the canonical axes
//! (the nasion above the nose tip, the mouth below, the chin's normal
//! pointing down), so a face tilted by 20 degrees loses landmarks and a
//! face given with the wrong `up` gets landmarks 100 mm off. The thesis
//! assumes upright scans. Here the pose is estimated by fitting an
//! average face to the scan: the synthetic generator's mean identity
//! ([`crate::synth::face::Identity::mean`]), its face region (chin to
//! above the brows, front-facing, about a thousand points: the neck, ears
//! and sides vary most between scans and are left out), placed with its
//! nose tip on the scan's (the face check's relief peak toward the
//! front) and turned about the front axis by each eighth of a turn, then
//! pulled onto the scan by a trimmed rigid point-to-plane ICP (the 70 %
//! closest pairs count, so a scan that covers less than the template, or
//! carries hair and shoulders, still fits). The best fit (trimmed RMS
//! distance) gives the rotation from the average face's upright frame to
//! the scan's.
//!
//! What the caller does with it ([`super::detect::detect_face`]): a face
//! whose best fit puts its up more than [`PoseParams::max_deg`] from the
//! declared up, and fits clearly better than any pose near the declared
//! one, or whose face parts ([`Pose::regions`]) lie on the surface only
//! in a pose far from the declared one, is refused as a wrong frame
//! (`landmarks.expert.frame_check`); and,
//! when asked (`landmarks.expert.pose_correct`, off by default), a face
//! tilted by more than [`PoseParams::min_deg`] (and less than `max_deg`)
//! is turned upright before the rules and the detector run, and its
//! landmarks are turned back. Smaller tilts are left alone: the upright
//! demo faces estimate at 3.7 degrees or less.
//!
//! For a scan whose axes are not known (`input.up = "auto"`),
//! [`estimate_frame`] fits the same average face from every side and
//! names the signed input axes nearest its up and front; the build then
//! reads the scan as if those had been declared.
//!
//! Not in the thesis; the choices and their measurements (on the demo's
//! synthetic faces, then on held-out scans) are in `docs/pose.md`.

use crate::frame::SignedAxis;
use crate::geometry::features::VertexFeatures;
use crate::geometry::kdtree::PointTree;
use crate::landmarks::LandmarkName;
use crate::mesh::{self, Mesh};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Fraction of the template's points whose pairs count in the fit and
/// its score (trimmed ICP).
const KEEP: f64 = 0.7;

/// Template points of the coarse fit of every start, and of the fine fit
/// of the best (about).
const COARSE_POINTS: usize = 250;
const FINE_POINTS: usize = 700;

/// Distance (mm) within which an average face's point counts as lying on
/// the scan ([`Pose::share`]).
pub const FIT_TOL_MM: f64 = 3.0;

/// The declared frame is refused when its fit's [`Pose::share`] is less
/// and a turned fit's more (chosen on the demo's synthetic faces, 24
/// synthetic faces twice as far from the mean and the face check's tuning
/// non-faces, docs/pose.md; real faces share less: SIMPOP 0.42 and up).
pub const MIN_FACE_SHARE: f64 = 0.55;

/// The smallest [`Pose::regions`] share of a face: the face check
/// refuses a mesh whose best fit has a region that shares less (the
/// tuning set's faces 0.67 and up, the non-faces its other tests pass
/// 0.14 and down; 0.4 at first, lowered after a held-out Surrey face
/// turned 20 degrees fitted its eyes at 0.33: docs/face-check.md).
pub const MIN_REGION_SHARE: f64 = 0.3;

/// A face's [`Pose::symmetry`] is at least this: the tuning faces
/// measure 0.88 and up, the tuning non-faces that have all four face
/// parts 0.75 and down (docs/face-check.md).
pub const MIN_SYMMETRY: f64 = 0.8;

/// The range of the average face's scale in the fine fit: the generator's
/// faces span 0.92 to 1.08 in each axis; people more.
const MIN_SCALE: f64 = 0.8;
const MAX_SCALE: f64 = 1.25;

/// Scan vertices the fit pairs with (at most; a regular subsample): a
/// query off the surface costs in proportion to the points near it.
const SCAN_POINTS: usize = 6_000;

/// Starts that get a coarse fit, after every start is scored as it stands.
const COARSE_STARTS: usize = 12;

/// The pose search's settings (`[landmarks.expert]` keys `pose`,
/// `pose_min_deg`, `pose_max_deg`, `pose_margin`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseParams {
    /// Tilts (degrees) up to which the face is left as declared.
    pub min_deg: f64,
    /// Largest angle (degrees) between the face's up and the declared up
    /// that is corrected; beyond it the declared frame is refused.
    pub max_deg: f64,
    /// A wrong frame is refused only when its fit is this many times
    /// better (trimmed RMS) than the best fit near the declared frame.
    pub margin: f64,
}

/// A rotation (rows), translation and uniform scale: `p -> s R p + t`.
pub type Similarity = ([[f64; 3]; 3], [f64; 3], f64);

/// The estimated pose of a scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Maps the average face (canonical upright frame, mm) onto the scan
    /// (its scale, the third member, is fitted in the last steps only).
    pub rigid: Similarity,
    /// Trimmed RMS (mm) of the fit: over the 70 % closest of the
    /// template's points, each one's distance to the tangent plane of its
    /// scan vertex, a point with no scan vertex within reach (or none whose
    /// normal agrees) counting at that reach.
    pub rms_mm: f64,
    /// Angle (degrees) between the face's up (`R ẑ`) and the declared up.
    pub up_deg: f64,
    /// Angle (degrees) between the face's front (`R ŷ`) and the declared front.
    pub front_deg: f64,
    /// The rotation's whole angle (degrees).
    pub angle_deg: f64,
    /// The best fit among the starts whose result lies within `max_deg`
    /// of the declared up (trimmed RMS, mm); None when none does.
    pub declared_rms_mm: Option<f64>,
    /// The declared-frame fit's rotation (degrees), when there is one.
    pub declared_angle_deg: Option<f64>,
    /// Share of the average face's points (the fine fit's 700) within
    /// [`FIT_TOL_MM`] of the scan's surface under the best fit: how much
    /// of the scan looks like this average face ([`MIN_FACE_SHARE`]; real
    /// faces share less than synthetic ones, docs/face-check.md).
    pub share: f64,
    /// The same under the best fit near the declared frame.
    pub declared_share: Option<f64>,
    /// The nose (22 mm about the tip), the right eye, the left eye (18 mm
    /// about the middle of each eye's corners) and the mouth (22 mm about
    /// the middle of its corners) of the average face, each refitted on
    /// its own from the best fit, and each one's share of points within
    /// [`FIT_TOL_MM`] of the surface: whether the scan has each part
    /// where a face has it, whatever its identity ([`MIN_REGION_SHARE`]).
    pub regions: [f64; 4],
    /// The mirror symmetry of the scan about the best fit's mid-sagittal
    /// plane: the share of the scan's face (its vertices paired with the
    /// average face's points), mirrored about that plane and refitted,
    /// that lies within [`FIT_TOL_MM`] of the scan ([`MIN_SYMMETRY`]). It
    /// asks nothing of the average face but where the face's middle lies.
    /// None unless asked for ([`estimate_with_mirror`]).
    pub symmetry: Option<f64>,
    /// [`Pose::regions`] of the best fit near the declared frame.
    pub declared_regions: Option<[f64; 4]>,
    /// [`Pose::regions`] of the fit farther than `max_deg` from the
    /// declared frame whose weakest part is best (None when every fit
    /// lies near it).
    pub turned_regions: Option<[f64; 4]>,
    /// That fit's up (`R ẑ`) in the declared frame.
    pub turned_up: Option<[f64; 3]>,
}

/// The parts of [`Pose::regions`], in order.
pub const REGIONS: [&str; 4] = ["nose", "right eye", "left eye", "mouth"];

impl Pose {
    /// Whether the declared frame is wrong: by the whole face's fit
    /// ([`Pose::turned_by_fit`]) or by its parts ([`Pose::parts_turned`]).
    pub fn wrong_frame(&self, p: &PoseParams) -> bool {
        self.turned_by_fit(p) || self.parts_turned()
    }

    /// The whole face's part of [`Pose::wrong_frame`]: the best fit lies
    /// more than `max_deg` from the declared frame and beats every fit
    /// near it by `margin`, or passes as a face where those do not.
    pub fn turned_by_fit(&self, p: &PoseParams) -> bool {
        let not_as_declared = self
            .declared_share
            .is_some_and(|d| d < MIN_FACE_SHARE && self.share >= MIN_FACE_SHARE);
        (self.up_deg > p.max_deg || self.front_deg > p.max_deg)
            && (not_as_declared
                || self
                    .declared_rms_mm
                    .is_none_or(|d| d > p.margin * self.rms_mm))
    }

    /// Whether the face's parts say the frame is wrong: near the declared
    /// frame some part of the average face finds no surface
    /// ([`MIN_REGION_SHARE`]) while turned away from it every part does.
    pub fn parts_turned(&self) -> bool {
        self.declared_regions
            .is_some_and(|d| weakest(&d) < MIN_REGION_SHARE)
            && self
                .turned_regions
                .is_some_and(|t| weakest(&t) >= MIN_REGION_SHARE)
    }

    /// The rotation that turns the scan upright (the caller turns it about
    /// the scan's centroid), when the declared frame stands, the best fit
    /// lies within `max_deg` of it and the face is tilted by more than
    /// `min_deg`: the best fit's inverse rotation.
    pub fn correction(&self, p: &PoseParams) -> Option<[[f64; 3]; 3]> {
        if self.wrong_frame(p) {
            return None;
        }
        let near = self.up_deg <= p.max_deg && self.front_deg <= p.max_deg;
        (near && self.angle_deg > p.min_deg).then(|| transpose(self.rigid.0))
    }

    /// The wrong-frame finding ([`Pose::wrong_frame`] with `p`) as a
    /// sentence (for the face's reasons).
    pub fn describe(&self, p: &PoseParams) -> String {
        let by_fit = self.turned_by_fit(p);
        let says = |up: [f64; 3]| {
            format!(
                "the face's up points along ({:+.2}, {:+.2}, {:+.2}) in the declared frame (+x right, +y front, +z up), {:.0} degrees from the declared up",
                up[0],
                up[1],
                up[2],
                angle_between(up, [0.0, 0.0, 1.0])
            )
        };
        let check = "check input.up and input.front (--up, --front)";
        match (by_fit, self.turned_up, self.turned_regions, self.declared_regions) {
            (false, Some(up), Some(t), Some(d)) => format!(
                "{}: turned that way an average face finds its nose, eyes and mouth on the scan (the weakest part {:.0} % within {FIT_TOL_MM} mm), near the declared frame it does not (the weakest {:.0} %); {check}",
                says(up),
                100.0 * weakest(&t),
                100.0 * weakest(&d)
            ),
            _ => format!(
                "{}: an average face fits the scan with {:.1} mm trimmed RMS turned that way, against {} near the declared frame; {check}",
                says(up_vector(&self.rigid.0)),
                self.rms_mm,
                self.declared_rms_mm
                    .map_or("no fit".to_string(), |d| format!("{d:.1} mm"))
            ),
        }
    }
}

/// The average face's points and nose tip.
struct Template {
    coarse: Points,
    fine: Points,
    tip: [f64; 3],
    /// Fine point indices of the nose, the right eye, the left eye, the mouth.
    regions: [Vec<usize>; 4],
}

/// Template points with their unit normals.
struct Points {
    p: Vec<[f64; 3]>,
    n: Vec<[f64; 3]>,
}

/// Pairs whose normals (the template's turned by the pose, the scan
/// vertex's) make more than about 53 degrees do not count: an upside-down
/// fit meets the nose's underside with its top, the brow with the chin.
const MIN_NORMAL_COS: f64 = 0.6;

fn template() -> &'static Template {
    static T: OnceLock<Template> = OnceLock::new();
    T.get_or_init(|| {
        use crate::synth::face;
        let id = face::Identity::mean();
        let lm = face::landmarks(&id);
        let tip = lm.get(LandmarkName::Pronasal).unwrap_or([0.0; 3]);
        let chin = lm.get(LandmarkName::Pogonion).unwrap_or([0.0; 3]);
        let nasion = lm.get(LandmarkName::Nasion).unwrap_or([0.0; 3]);
        let (m, _) = face::sample_grid(&id, 20_000);
        let normals = m.vertex_normals();
        let region: Vec<([f64; 3], [f64; 3])> = m
            .positions
            .iter()
            .zip(&normals)
            .filter(|(p, n)| {
                p[2] >= chin[2] - 8.0
                    && p[2] <= nasion[2] + 35.0
                    && p[0].abs() <= 65.0
                    && n[1] > 0.3
            })
            .map(|(p, n)| (*p, *n))
            .collect();
        let every = |k: usize| {
            let stride = (region.len() / k).max(1);
            Points {
                p: region.iter().map(|x| x.0).step_by(stride).collect(),
                n: region.iter().map(|x| x.1).step_by(stride).collect(),
            }
        };
        let fine = every(FINE_POINTS);
        let get = |n: LandmarkName| lm.get(n).unwrap_or([0.0; 3]);
        let mid = |a: LandmarkName, b: LandmarkName| mesh::scale(mesh::add(get(a), get(b)), 0.5);
        let centres = [
            (tip, 22.0),
            (
                mid(
                    LandmarkName::EndocanthionRight,
                    LandmarkName::ExocanthionRight,
                ),
                18.0,
            ),
            (
                mid(
                    LandmarkName::EndocanthionLeft,
                    LandmarkName::ExocanthionLeft,
                ),
                18.0,
            ),
            (
                mid(LandmarkName::CheilionRight, LandmarkName::CheilionLeft),
                22.0,
            ),
        ];
        let regions = centres.map(|(c, r)| {
            (0..fine.p.len())
                .filter(|&i| mesh::dist(fine.p[i], c) < r)
                .collect()
        });
        Template {
            coarse: every(COARSE_POINTS),
            fine,
            tip,
            regions,
        }
    })
}

/// The transpose (for a rotation, its inverse).
pub fn transpose(r: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [
        [r[0][0], r[1][0], r[2][0]],
        [r[0][1], r[1][1], r[2][1]],
        [r[0][2], r[1][2], r[2][2]],
    ]
}

/// The product `a b`: the rotation `b` then `a`.
pub fn compose(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// `r p`.
pub fn rotate(r: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [mesh::dot(r[0], p), mesh::dot(r[1], p), mesh::dot(r[2], p)]
}

/// The rotation by `w` (axis times angle, radians; Rodrigues).
fn rodrigues(w: [f64; 3]) -> [[f64; 3]; 3] {
    let th = mesh::norm(w);
    if th < 1e-15 {
        return [[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]];
    }
    let k = mesh::scale(w, 1.0 / th);
    let (s, c) = th.sin_cos();
    let v = 1.0 - c;
    [
        [
            c + k[0] * k[0] * v,
            k[0] * k[1] * v - k[2] * s,
            k[0] * k[2] * v + k[1] * s,
        ],
        [
            k[1] * k[0] * v + k[2] * s,
            c + k[1] * k[1] * v,
            k[1] * k[2] * v - k[0] * s,
        ],
        [
            k[2] * k[0] * v - k[1] * s,
            k[2] * k[1] * v + k[0] * s,
            c + k[2] * k[2] * v,
        ],
    ]
}

/// The rotation by `deg` degrees about `axis` (any length but zero).
pub fn rotation(axis: [f64; 3], deg: f64) -> [[f64; 3]; 3] {
    rodrigues(mesh::scale(axis, deg.to_radians() / mesh::norm(axis)))
}

/// The whole angle (degrees) of the rotation `r`.
pub fn rotation_angle(r: &[[f64; 3]; 3]) -> f64 {
    (0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// The rotation by `deg` degrees about the front axis (+y), +x toward +z.
fn about_front(deg: f64) -> [[f64; 3]; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]]
}

fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    mesh::dot(a, b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The scan side of the fit.
struct Target<'a> {
    tree: PointTree,
    positions: &'a [[f64; 3]],
    normals: &'a [[f64; 3]],
}

impl<'a> Target<'a> {
    /// The scan side of the fit over these vertices and unit normals.
    fn new(positions: &'a [[f64; 3]], normals: &'a [[f64; 3]]) -> Self {
        Target {
            tree: PointTree::new(positions),
            positions,
            normals,
        }
    }
}

/// Every start's index with its score as it stands (the coarse points,
/// pairs within 10 mm), best first (ties to the earlier start).
fn ranked(target: &Target, starts: &[Similarity]) -> Vec<(f64, usize)> {
    let tpl = template();
    let mut first: Vec<(f64, usize)> = starts
        .iter()
        .enumerate()
        .map(|(k, s)| (score(target, &tpl.coarse, s, 10.0), k))
        .collect();
    first.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    first
}

/// The coarse fit of a start: 6 rigid steps of the coarse points (pairs
/// within 30 mm), and its score there.
fn coarse_fit(target: &Target, start: Similarity) -> (f64, Similarity) {
    let tpl = template();
    let p = icp(target, &tpl.coarse, start, 6, 30.0, false);
    (score(target, &tpl.coarse, &p, 30.0), p)
}

/// The fine fit of a coarse fit: 6 rigid steps of the fine points (pairs
/// within 20 mm), then 12 with the scale (within 15 mm), and its trimmed
/// RMS there.
fn fine_fit(target: &Target, start: Similarity) -> (f64, Similarity) {
    let tpl = template();
    let reach = 15.0;
    let p = icp(target, &tpl.fine, start, 6, 20.0, false);
    let p = icp(target, &tpl.fine, p, 12, reach, true);
    (score(target, &tpl.fine, &p, reach), p)
}

/// The scan vertex paired with template point `p` (normal `n`) under
/// `pose`: the nearest within `reach` whose normal agrees
/// ([`MIN_NORMAL_COS`]), with the turned point and the squared distance.
fn pair(
    target: &Target,
    pose: &Similarity,
    p: [f64; 3],
    n: [f64; 3],
    reach: f64,
) -> Option<([f64; 3], usize, f64)> {
    let q = mesh::add(mesh::scale(rotate(&pose.0, p), pose.2), pose.1);
    let (j, d2) = target.tree.nearest(q, reach)?;
    (mesh::dot(rotate(&pose.0, n), target.normals[j]) >= MIN_NORMAL_COS).then_some((q, j, d2))
}

/// The signed distance (mm) of template point `p` (normal `n`) under
/// `pose` to the tangent plane of its paired scan vertex ([`pair`]):
/// free of the scan's sampling density, unlike the distance to the
/// vertex. None without a pair.
fn plane_distance(
    target: &Target,
    pose: &Similarity,
    p: [f64; 3],
    n: [f64; 3],
    reach: f64,
) -> Option<f64> {
    pair(target, pose, p, n, reach)
        .map(|(q, j, _)| mesh::dot(target.normals[j], mesh::sub(q, target.positions[j])))
}

/// The trimmed score (RMS, mm) of `pose` over the template `points`: each
/// point's distance to the tangent plane of its paired scan vertex, the
/// pair limited to `reach` (a point without a pair counts at `reach`).
fn score(target: &Target, points: &Points, pose: &Similarity, reach: f64) -> f64 {
    let mut d2: Vec<f64> = points
        .p
        .iter()
        .zip(&points.n)
        .map(|(p, n)| plane_distance(target, pose, *p, *n, reach).map_or(reach * reach, |d| d * d))
        .collect();
    let keep = ((KEEP * d2.len() as f64) as usize).max(1);
    d2.sort_by(f64::total_cmp);
    (d2[..keep].iter().sum::<f64>() / keep as f64).sqrt()
}

/// The share of `points` whose pair under `pose` (within 10 mm, normals
/// agreeing) lies within [`FIT_TOL_MM`] of its scan vertex's tangent plane.
fn share(target: &Target, points: &Points, pose: &Similarity) -> f64 {
    let hits = points
        .p
        .iter()
        .zip(&points.n)
        .filter(|(p, n)| {
            plane_distance(target, pose, **p, **n, 10.0).is_some_and(|d| d.abs() < FIT_TOL_MM)
        })
        .count();
    hits as f64 / points.p.len().max(1) as f64
}

/// `iters` steps of trimmed point-to-plane ICP from `pose` (a similarity
/// when `scaled`: the scale within [`MIN_SCALE`]..[`MAX_SCALE`]).
fn icp(
    target: &Target,
    points: &Points,
    mut pose: Similarity,
    iters: usize,
    reach: f64,
    scaled: bool,
) -> Similarity {
    let keep = ((KEEP * points.p.len() as f64) as usize).max(1);
    let mut pairs: Vec<(f64, [f64; 3], usize)> = Vec::with_capacity(points.p.len());
    for _ in 0..iters {
        pairs.clear();
        for (p, n) in points.p.iter().zip(&points.n) {
            if let Some((q, j, d2)) = pair(target, &pose, *p, *n, reach) {
                pairs.push((d2, q, j));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
        pairs.truncate(keep);
        if pairs.len() < 12 {
            break;
        }
        let n = pairs.len() as f64;
        let mut c = [0.0; 3];
        for (_, q, _) in &pairs {
            c = mesh::add(c, mesh::scale(*q, 1.0 / n));
        }
        // Normal equations of Σ (n·(q - s) + ((q - c) × n)·w + n·τ
        // + σ n·(q - c))², σ (the scale's step) held at 0 unless `scaled`.
        let mut h = nalgebra::SMatrix::<f64, 7, 7>::zeros();
        let mut g = nalgebra::SVector::<f64, 7>::zeros();
        for (_, q, j) in &pairs {
            let s = target.positions[*j];
            let nn = target.normals[*j];
            let e = mesh::dot(nn, mesh::sub(*q, s));
            let d = mesh::sub(*q, c);
            let a = mesh::cross(d, nn);
            let sigma = if scaled { mesh::dot(nn, d) } else { 0.0 };
            let row = nalgebra::SVector::<f64, 7>::from_column_slice(&[
                a[0], a[1], a[2], nn[0], nn[1], nn[2], sigma,
            ]);
            h += row * row.transpose();
            g += row * e;
        }
        // A little damping keeps the sliding directions of a smooth patch
        // from running away.
        let damp = 1e-3 * h.trace() / 7.0 + 1e-9;
        for k in 0..7 {
            h[(k, k)] += damp;
        }
        let Some(x) = h.cholesky().map(|ch| ch.solve(&(-g))) else {
            break;
        };
        if x.iter().any(|v| !v.is_finite()) {
            break;
        }
        let dr = rodrigues([x[0], x[1], x[2]]);
        let tau = [x[3], x[4], x[5]];
        // The scale stays within MIN_SCALE..MAX_SCALE.
        let k = (pose.2 * (1.0 + x[6])).clamp(MIN_SCALE, MAX_SCALE) / pose.2;
        // q' = k dR (q - c) + c + τ.
        let r = compose(dr, pose.0);
        let t = mesh::add(
            mesh::add(mesh::scale(rotate(&dr, mesh::sub(pose.1, c)), k), c),
            tau,
        );
        pose = (r, t, pose.2 * k);
        if x.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            break;
        }
    }
    pose
}

/// Nose tip candidates: the thesis's nose tip (3.2.3, "closest": the
/// mean of the 20 vertices nearest the viewer) along the front axis and
/// along eight directions 30 degrees from it (up, down, left, right and
/// between): on a face tilted by 20 degrees the nearest point may be the
/// chin or the brow, and one of the nine is the nose. Candidates within
/// 8 mm of an earlier one are dropped.
pub fn front_tips(mesh: &Mesh) -> Vec<[f64; 3]> {
    let (s, c) = 30f64.to_radians().sin_cos();
    let mut dirs = vec![[0.0, 1.0, 0.0]];
    for k in 0..8 {
        let (sa, ca) = (45.0 * k as f64).to_radians().sin_cos();
        dirs.push([s * ca, c, s * sa]);
    }
    let finite = finite_vertices(mesh);
    let mut tips: Vec<[f64; 3]> = Vec::new();
    for d in dirs {
        let Some(c) = tip_along(mesh, &finite, d) else {
            return tips;
        };
        if tips.iter().all(|t| mesh::dist(*t, c) > 8.0) {
            tips.push(c);
        }
    }
    tips
}

/// The indices of `mesh`'s vertices with finite coordinates.
fn finite_vertices(mesh: &Mesh) -> Vec<usize> {
    (0..mesh.positions.len())
        .filter(|&i| mesh.positions[i].iter().all(|c| c.is_finite()))
        .collect()
}

/// The thesis's "closest" nose tip along the direction `d`: the mean of
/// the 20 vertices of `finite` (indices into `mesh`) furthest along it
/// (all of them when fewer). None when `finite` is empty.
fn tip_along(mesh: &Mesh, finite: &[usize], d: [f64; 3]) -> Option<[f64; 3]> {
    let k = finite.len().min(20);
    if k == 0 {
        return None;
    }
    let mut idx = finite.to_vec();
    let h = |i: usize| mesh::dot(d, mesh.positions[i]);
    idx.select_nth_unstable_by(k - 1, |&a, &b| h(b).total_cmp(&h(a)).then(a.cmp(&b)));
    let mut c = [0.0; 3];
    for &i in &idx[..k] {
        c = mesh::add(c, mesh::scale(mesh.positions[i], 1.0 / k as f64));
    }
    Some(c)
}

/// Estimates the pose of `mesh` (canonical frame as declared, mm) with
/// its unit vertex `normals`, starting from each nose tip candidate of
/// `tips` (the face check's relief peak, [`front_tips`]). `max_deg` is the
/// limit of a pose near the declared frame ([`PoseParams::max_deg`]).
/// None for a mesh with too few vertices to fit, or no tip. The mirror
/// symmetry is not measured ([`estimate_with_mirror`] does).
pub fn estimate(
    mesh: &Mesh,
    normals: &[[f64; 3]],
    tips: &[[f64; 3]],
    max_deg: f64,
) -> Option<Pose> {
    estimate_with(mesh, normals, tips, max_deg, false)
}

/// [`estimate`], and the best fit's [`Pose::symmetry`] measured (the face
/// check needs it; the frame does not).
pub fn estimate_with_mirror(
    mesh: &Mesh,
    normals: &[[f64; 3]],
    tips: &[[f64; 3]],
    max_deg: f64,
) -> Option<Pose> {
    estimate_with(mesh, normals, tips, max_deg, true)
}

fn estimate_with(
    mesh: &Mesh,
    normals: &[[f64; 3]],
    tips: &[[f64; 3]],
    max_deg: f64,
    mirror: bool,
) -> Option<Pose> {
    if mesh.positions.len() < 100 || normals.len() != mesh.positions.len() || tips.is_empty() {
        return None;
    }
    let tpl = template();
    let (positions, sub_normals) = subsample(mesh, normals);
    let target = Target::new(&positions, &sub_normals);
    // Eight starts about the front axis for each tip, the template's tip
    // on the candidate; the first start of the first tip is the declared
    // frame.
    let mut starts: Vec<Similarity> = Vec::new();
    for tip in tips {
        for k in 0..8 {
            let r = about_front(45.0 * k as f64);
            starts.push((r, mesh::sub(*tip, rotate(&r, tpl.tip)), 1.0));
        }
    }
    // Every start scored as it stands, the best twelve (and the declared
    // start) fitted coarsely, then the best three of those (and the
    // declared start) refined.
    let first = ranked(&target, &starts);
    let mut chosen: Vec<usize> = first.iter().take(COARSE_STARTS).map(|x| x.1).collect();
    if !chosen.contains(&0) {
        chosen.push(0);
    }
    let coarse: Vec<(f64, Similarity)> = chosen
        .iter()
        .map(|&k| coarse_fit(&target, starts[k]))
        .collect();
    let mut order: Vec<usize> = (0..coarse.len()).collect();
    order.sort_by(|&a, &b| coarse[a].0.total_cmp(&coarse[b].0).then(a.cmp(&b)));
    let declared_start = chosen.iter().position(|&k| k == 0).unwrap_or(0);
    let mut refine: Vec<usize> = order.iter().copied().take(3).collect();
    if !refine.contains(&declared_start) {
        refine.push(declared_start);
    }
    let fits: Vec<(f64, Similarity)> = refine
        .iter()
        .map(|&k| fine_fit(&target, coarse[k].1))
        .collect();
    let up_of = |r: &[[f64; 3]; 3]| angle_between(up_vector(r), [0.0, 0.0, 1.0]);
    let front_of = |r: &[[f64; 3]; 3]| angle_between([r[0][1], r[1][1], r[2][1]], [0.0, 1.0, 0.0]);
    // Every fit's parts, and the fits by index: the best (least score),
    // the best near the declared frame, and the one away from it whose
    // weakest part lies best on the surface (ties to the better score).
    let parts: Vec<[f64; 4]> = fits.iter().map(|f| region_shares(&target, &f.1)).collect();
    let by_score = |a: &usize, b: &usize| fits[*a].0.total_cmp(&fits[*b].0).then(a.cmp(b));
    let best = (0..fits.len()).min_by(by_score)?;
    let near = |k: &usize| {
        let r = &fits[*k].1 .0;
        up_of(r) <= max_deg && front_of(r) <= max_deg
    };
    let declared = (0..fits.len()).filter(near).min_by(by_score);
    let by_parts = |a: &usize, b: &usize| {
        weakest(&parts[*a])
            .total_cmp(&weakest(&parts[*b]))
            .then(by_score(b, a))
    };
    let turned = (0..fits.len()).filter(|k| !near(k)).max_by(by_parts);
    let (rms, fit) = fits[best];
    Some(Pose {
        rigid: fit,
        rms_mm: rms,
        up_deg: up_of(&fit.0),
        front_deg: front_of(&fit.0),
        angle_deg: rotation_angle(&fit.0),
        declared_rms_mm: declared.map(|d| fits[d].0),
        declared_angle_deg: declared.map(|d| rotation_angle(&fits[d].1 .0)),
        share: share(&target, &tpl.fine, &fit),
        regions: parts[best],
        symmetry: mirror.then(|| symmetry(mesh, &target, &fit)),
        declared_share: declared.map(|d| share(&target, &tpl.fine, &fits[d].1)),
        declared_regions: declared.map(|d| parts[d]),
        turned_regions: turned.map(|t| parts[t]),
        turned_up: turned.map(|t| up_vector(&fits[t].1 .0)),
    })
}

/// What the frame search found for a scan given with `up = "auto"`
/// ([`estimate_frame`]): the signed input axes nearest the fitted average
/// face's up and front, and how well that fit and the best fit in any
/// other such frame lie on the scan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameFound {
    /// The input axis nearest the face's up.
    pub up: SignedAxis,
    /// The input axis nearest the face's front (another axis than `up`).
    pub front: SignedAxis,
    /// Angle (degrees) between the fitted face's up and `up`: the tilt
    /// left once the scan is read in the chosen frame.
    pub up_off_deg: f64,
    /// Angle (degrees) between the fitted face's front and `front`.
    pub front_off_deg: f64,
    /// Trimmed RMS (mm) of the chosen fit ([`Pose::rms_mm`]).
    pub rms_mm: f64,
    /// The weakest of the chosen fit's face parts ([`Pose::regions`]).
    pub weakest_part: f64,
    /// The best fit that snaps to another frame: its trimmed RMS (mm)
    /// and weakest part; None when every fit refined snaps to the same.
    pub other: Option<(f64, f64)>,
}

impl FrameFound {
    /// The frame as `up/front`, e.g. `+y/+z`.
    pub fn axes(&self) -> String {
        format!("{}/{}", self.up, self.front)
    }
}

/// The frame search's nose-tip directions: each of the six axes, and
/// eight directions 30 degrees from each (as [`front_tips`] around the
/// declared front), in a fixed order. A face tilted by 20 degrees has its
/// nose furthest along one of them; the 26 directions of a cube's faces,
/// edges and corners missed 2 in 12 such faces, and an even lattice of 100
/// directions cost half as much again (docs/pose.md).
fn search_directions() -> Vec<[f64; 3]> {
    let (s30, c30) = 30f64.to_radians().sin_cos();
    let mut dirs = Vec::with_capacity(54);
    for a in 0..3 {
        for sign in [1.0, -1.0] {
            let mut d = [0.0; 3];
            d[a] = sign;
            dirs.push(d);
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for k in 0..8 {
                let (sa, ca) = (45.0 * k as f64).to_radians().sin_cos();
                let mut v = [0.0; 3];
                v[a] = sign * c30;
                v[b] = s30 * ca;
                v[c] = s30 * sa;
                dirs.push(v);
            }
        }
    }
    dirs
}

/// A rotation taking the average face's front (+y) to the unit vector
/// `d`, its up (+z) to the direction nearest +z (nearest +y when `d` is
/// nearly vertical) at right angles to `d`.
fn facing(d: [f64; 3]) -> [[f64; 3]; 3] {
    let h = if d[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let z = mesh::sub(h, mesh::scale(d, mesh::dot(h, d)));
    let z = mesh::scale(z, 1.0 / mesh::norm(z));
    let x = mesh::cross(d, z);
    // Columns x, d, z: the images of the average face's axes.
    [[x[0], d[0], z[0]], [x[1], d[1], z[1]], [x[2], d[2], z[2]]]
}

/// The signed axes nearest the face's up and front under the rotation
/// `r` (the front among the two axes the up does not take).
fn snap(r: &[[f64; 3]; 3]) -> (SignedAxis, SignedAxis) {
    let up = up_vector(r);
    let front = [r[0][1], r[1][1], r[2][1]];
    let pick = |v: [f64; 3], not: Option<usize>| {
        let axis = (0..3)
            .filter(|&k| Some(k) != not)
            .max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()).then(b.cmp(&a)))
            .unwrap_or(0);
        SignedAxis {
            axis,
            sign: if v[axis] < 0.0 { -1.0 } else { 1.0 },
        }
    };
    let u = pick(up, None);
    (u, pick(front, Some(u.axis)))
}

/// A fit whose face parts all find the surface is chosen over one with
/// less RMS whose parts do not, when within this factor of it (the
/// declared frame's `pose_margin` default).
const FRAME_MARGIN: f64 = 1.2;

/// Candidates the frame search refines, each the best coarse fit of a
/// different frame.
const FRAME_CANDIDATES: usize = 3;

/// The frame of a scan read in its own axes (mm) with its unit vertex
/// `normals`, for `up = "auto"`: the average face is fitted as in
/// [`estimate`], but from nose-tip candidates furthest along each of 54
/// directions around the scan (`search_directions`, not only toward a
/// declared front), each start facing its direction and turned about it
/// by each eighth of a turn. The coarse fits are grouped by the frame
/// they snap to (`snap`), the best of each of the `FRAME_CANDIDATES`
/// best frames refined, and the one with the least trimmed RMS chosen
/// (unless a part of it finds no surface and a fit whose parts all do
/// comes within `FRAME_MARGIN`). None for a mesh with too few vertices
/// to fit.
pub fn estimate_frame(mesh: &Mesh, normals: &[[f64; 3]]) -> Option<FrameFound> {
    if mesh.positions.len() < 100 || normals.len() != mesh.positions.len() {
        return None;
    }
    let tpl = template();
    let (positions, sub_normals) = subsample(mesh, normals);
    let target = Target::new(&positions, &sub_normals);
    let finite = finite_vertices(mesh);
    let mut starts: Vec<Similarity> = Vec::new();
    for d in search_directions() {
        let tip = tip_along(mesh, &finite, d)?;
        // The same tip found along two directions gets the starts of
        // each: they face differently.
        let base = facing(d);
        for q in 0..8 {
            let r = compose(rotation(d, 45.0 * q as f64), base);
            starts.push((r, mesh::sub(tip, rotate(&r, tpl.tip)), 1.0));
        }
    }
    let first = ranked(&target, &starts);
    let mut coarse: Vec<(f64, Similarity)> = first
        .iter()
        .take(COARSE_STARTS)
        .map(|&(_, k)| coarse_fit(&target, starts[k]))
        .collect();
    coarse.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut frames: Vec<(SignedAxis, SignedAxis)> = Vec::new();
    let mut picked: Vec<Similarity> = Vec::new();
    for (_, p) in &coarse {
        let f = snap(&p.0);
        if !frames.contains(&f) && frames.len() < FRAME_CANDIDATES {
            frames.push(f);
            picked.push(*p);
        }
    }
    let mut fits: Vec<(f64, Similarity, f64)> = picked
        .iter()
        .map(|p0| {
            let (rms, p) = fine_fit(&target, *p0);
            (rms, p, weakest(&region_shares(&target, &p)))
        })
        .collect();
    // The least RMS, unless some part of it finds no surface and a fit
    // whose parts all do comes within FRAME_MARGIN of it: a face tilted and
    // read upside down can fit with a little less RMS than upright while its
    // eyes or mouth find nothing; a tilted face read right can lose a part
    // too, and then fits clearly better.
    fits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let whole = |f: &(f64, Similarity, f64)| f.2 >= MIN_REGION_SHARE;
    let best = fits.first()?;
    let chosen = if whole(best) {
        0
    } else {
        fits.iter()
            .position(|f| whole(f) && f.0 <= FRAME_MARGIN * best.0)
            .unwrap_or(0)
    };
    let (rms, fit, part) = fits[chosen];
    let (up, front) = snap(&fit.0);
    let other = fits
        .iter()
        .find(|f| snap(&f.1 .0) != (up, front))
        .map(|f| (f.0, f.2));
    Some(FrameFound {
        up,
        front,
        up_off_deg: angle_between(up_vector(&fit.0), up.vector()),
        front_off_deg: angle_between([fit.0[0][1], fit.0[1][1], fit.0[2][1]], front.vector()),
        rms_mm: rms,
        weakest_part: part,
        other,
    })
}

/// The scan's vertices and normals the fit pairs with: a regular
/// subsample of at most [`SCAN_POINTS`].
fn subsample(mesh: &Mesh, normals: &[[f64; 3]]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let stride = mesh.positions.len().div_ceil(SCAN_POINTS);
    (
        mesh.positions.iter().copied().step_by(stride).collect(),
        normals.iter().copied().step_by(stride).collect(),
    )
}

/// The smallest of the parts' shares.
pub fn weakest(regions: &[f64; 4]) -> f64 {
    regions.iter().copied().fold(1.0, f64::min)
}

/// The average face's up (`R ẑ`) under the rotation `r`.
fn up_vector(r: &[[f64; 3]; 3]) -> [f64; 3] {
    [r[0][2], r[1][2], r[2][2]]
}

/// The mirror symmetry of the scan's face under the fit `pose`: the scan
/// vertices paired with the average face's points, mirrored about the
/// face's mid-sagittal plane (the template's x = 0 carried by `pose`), the
/// mirror refitted rigidly onto the scan (8 steps, pairs within 10 mm),
/// then the share of mirrored vertices within [`FIT_TOL_MM`] of the scan
/// (normals agreeing), leaving out those that fell off the scan's edge
/// (whose nearest vertex of the mesh lies on its boundary).
fn symmetry(mesh: &Mesh, target: &Target, pose: &Similarity) -> f64 {
    let tpl = template();
    let mut js: Vec<usize> = tpl
        .fine
        .p
        .iter()
        .zip(&tpl.fine.n)
        .filter_map(|(p, n)| pair(target, pose, *p, *n, 10.0).map(|x| x.1))
        .collect();
    js.sort_unstable();
    js.dedup();
    if js.len() < 50 {
        return 0.0;
    }
    let back = transpose(pose.0);
    let mirror = |v: [f64; 3]| {
        let mut u = rotate(&back, v);
        u[0] = -u[0];
        rotate(&pose.0, u)
    };
    let mirrored = Points {
        p: js
            .iter()
            .map(|&j| mesh::add(mirror(mesh::sub(target.positions[j], pose.1)), pose.1))
            .collect(),
        n: js.iter().map(|&j| mirror(target.normals[j])).collect(),
    };
    let identity = (
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0; 3],
        1.0,
    );
    let fit = icp(target, &mirrored, identity, 8, 10.0, false);
    // A mirrored vertex with no scan vertex within 10 mm whose nearest
    // vertex of the whole mesh lies on its edge fell off the scan (into a
    // hole, or onto a side the scanner did not see): it is not counted. A
    // closed surface has no edge, so all of a blob's misses count.
    let mut rim: Option<(PointTree, Vec<bool>)> = None;
    let (mut seen, mut hits) = (0usize, 0usize);
    for (p, n) in mirrored.p.iter().zip(&mirrored.n) {
        let q = mesh::add(mesh::scale(rotate(&fit.0, *p), fit.2), fit.1);
        if target.tree.nearest(q, 10.0).is_none() {
            let (all, edge) = rim.get_or_insert_with(|| {
                let topo = crate::geometry::topology::EdgeTopology::new(
                    mesh.positions.len(),
                    &mesh.triangles,
                );
                (PointTree::new(&mesh.positions), topo.boundary_vertices())
            });
            if all
                .nearest(q, f64::INFINITY)
                .is_some_and(|(k, _)| edge.get(k).copied().unwrap_or(false))
            {
                continue;
            }
        }
        seen += 1;
        hits += plane_distance(target, &fit, *p, *n, 10.0).is_some_and(|d| d.abs() < FIT_TOL_MM)
            as usize;
    }
    if seen < 50 {
        return 0.0;
    }
    hits as f64 / seen as f64
}

/// [`Pose::regions`] of the fit `pose`: each region of the average face
/// refitted on its own from `pose` (8 rigid steps, pairs within 10 mm),
/// then its [`share`] (or its share under `pose`, when that is more).
fn region_shares(target: &Target, pose: &Similarity) -> [f64; 4] {
    let tpl = template();
    tpl.regions.each_ref().map(|idx| {
        let pts = Points {
            p: idx.iter().map(|&i| tpl.fine.p[i]).collect(),
            n: idx.iter().map(|&i| tpl.fine.n[i]).collect(),
        };
        let refit = icp(target, &pts, *pose, 8, 10.0, false);
        // The refit only helps: a few dozen points can slide off a part
        // the whole face's fit had found.
        share(target, &pts, &refit).max(share(target, &pts, pose))
    })
}

/// `mesh` and its `features` turned by `r` about `centre`: positions,
/// normals and principal directions (the scalar features do not change
/// with a rotation).
pub fn turned(
    mesh: &Mesh,
    features: &VertexFeatures,
    r: &[[f64; 3]; 3],
    centre: [f64; 3],
) -> (Mesh, VertexFeatures) {
    let mut m = mesh.clone();
    for p in &mut m.positions {
        *p = turn_about(r, centre, *p);
    }
    let mut f = features.clone();
    for v in [&mut f.normals, &mut f.dir1, &mut f.dir2] {
        for x in v.iter_mut() {
            *x = rotate(r, *x);
        }
    }
    (m, f)
}

/// `p` turned by `r` about `centre`.
pub fn turn_about(r: &[[f64; 3]; 3], centre: [f64; 3], p: [f64; 3]) -> [f64; 3] {
    mesh::add(rotate(r, mesh::sub(p, centre)), centre)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_face() -> (Mesh, Vec<[f64; 3]>, [f64; 3]) {
        let id = crate::synth::face::Identity::mean();
        let (m, _) = crate::synth::face::sample_grid(&id, 30_000);
        let n = m.vertex_normals();
        let tip = crate::synth::face::landmarks(&id)
            .get(LandmarkName::Pronasal)
            .unwrap();
        (m, n, tip)
    }

    fn turned(m: &Mesh, n: &[[f64; 3]], r: &[[f64; 3]; 3], c: [f64; 3]) -> (Mesh, Vec<[f64; 3]>) {
        let mut t = m.clone();
        for p in &mut t.positions {
            *p = turn_about(r, c, *p);
        }
        (t, n.iter().map(|v| rotate(r, *v)).collect())
    }

    #[test]
    fn the_average_face_itself_is_upright() {
        let (m, n, tip) = mean_face();
        let p = estimate(&m, &n, &[tip], 45.0).unwrap();
        assert!(p.angle_deg < 1.0, "{p:?}");
        // Nearest-vertex distances to a subsample of about 3 mm spacing.
        assert!(p.rms_mm < 2.0, "{p:?}");
        assert!((p.rigid.2 - 1.0).abs() < 0.01, "{p:?}");
        assert!(p.share > 0.99, "{p:?}");
        let params = PoseParams {
            min_deg: 5.0,
            max_deg: 45.0,
            margin: 1.5,
        };
        assert!(!p.wrong_frame(&params));
        assert_eq!(p.correction(&params), None);
    }

    #[test]
    fn a_larger_face_is_fitted_with_its_scale_and_a_dome_is_not_a_face() {
        let (m, n, tip) = mean_face();
        let mut big = m.clone();
        for p in &mut big.positions {
            *p = mesh::scale(*p, 1.15);
        }
        let p = estimate(&big, &n, &[mesh::scale(tip, 1.15)], 45.0).unwrap();
        // On a surface seen from the front a scale about the centre is
        // almost a slide, so the fit approaches the scale slowly; the
        // share is what it is for.
        assert!(p.rigid.2 > 1.1 && p.rigid.2 < 1.16, "{p:?}");
        assert!(p.share > 0.95, "{p:?}");
        // The scale stays within its range.
        for p in &mut big.positions {
            *p = mesh::scale(*p, 2.0);
        }
        let p = estimate(&big, &n, &[mesh::scale(tip, 2.3)], 45.0).unwrap();
        assert!(p.rigid.2 <= MAX_SCALE, "{p:?}");
        // A sphere of a head's size fits a face nowhere.
        let s = crate::geometry::primitives::icosphere(5, 100.0);
        let sn = s.vertex_normals();
        let p = estimate(&s, &sn, &front_tips(&s), 45.0).unwrap();
        assert!(p.share < MIN_FACE_SHARE, "{p:?}");
    }

    #[test]
    fn a_known_tilt_is_recovered_and_a_half_turn_is_a_wrong_frame() {
        let (m, n, tip) = mean_face();
        let params = PoseParams {
            min_deg: 5.0,
            max_deg: 45.0,
            margin: 1.5,
        };
        // 20 degrees about a skew axis.
        let r = rotation([0.6, 0.3, 0.742_0], 20.0);
        let (t, tn) = turned(&m, &n, &r, tip);
        let p = estimate(&t, &tn, &[tip], 45.0).unwrap();
        assert!((p.angle_deg - 20.0).abs() < 1.0, "{p:?}");
        let back = p
            .correction(&params)
            .expect("a 20 degree tilt is corrected");
        // The correction undoes the tilt.
        let e = compose(back, r);
        assert!(rotation_angle(&e) < 1.0, "{e:?}");
        // Upside down: the face's up is the declared down.
        let (t, tn) = turned(&m, &n, &about_front(180.0), tip);
        let p = estimate(&t, &tn, &[tip], 45.0).unwrap();
        assert!(p.up_deg > 170.0, "{p:?}");
        assert!(p.wrong_frame(&params), "{p:?}");
        assert!(
            p.describe(&params).contains("180 degrees"),
            "{}",
            p.describe(&params)
        );
    }

    #[test]
    fn the_mirror_leaves_out_what_the_scanner_did_not_see() {
        // The mean face is mirror-symmetric by construction.
        let (m, n, tip) = mean_face();
        let sym = |m: &Mesh, n: &[[f64; 3]]| {
            estimate_with_mirror(m, n, &[tip], 45.0)
                .unwrap()
                .symmetry
                .expect("the mirror was measured")
        };
        let whole = sym(&m, &n);
        assert!(whole > 0.97, "{whole}");
        // Its left side cut off beyond 25 mm from the middle (a scan
        // that did not see it): the mirrored right side falls off the
        // scan's edge and is left out, so the face stays symmetric.
        let keep: Vec<bool> = m.positions.iter().map(|q| q[0] > -25.0).collect();
        let mut index = vec![u32::MAX; keep.len()];
        let mut cut = Mesh::new(Vec::new(), Vec::new());
        for (i, q) in m.positions.iter().enumerate() {
            if keep[i] {
                index[i] = cut.positions.len() as u32;
                cut.positions.push(*q);
            }
        }
        cut.triangles = m
            .triangles
            .iter()
            .filter(|t| t.iter().all(|&i| keep[i as usize]))
            .map(|t| t.map(|i| index[i as usize]))
            .collect();
        let nc = cut.vertex_normals();
        let cut_sym = sym(&cut, &nc);
        assert!(cut_sym > 0.95, "{cut_sym}");
        // The same side moved 15 mm forward instead is not symmetric.
        let mut moved = m.clone();
        for q in &mut moved.positions {
            if q[0] < -25.0 {
                q[1] += 15.0;
            }
        }
        let nm = moved.vertex_normals();
        let moved_sym = sym(&moved, &nm);
        assert!(moved_sym < MIN_SYMMETRY, "{moved_sym}");
        // Without the mirror asked for, none is measured.
        assert_eq!(estimate(&m, &n, &[tip], 45.0).unwrap().symmetry, None);
    }
}
