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
//! What the caller does with it ([`detect_face`](crate::landmarks::detect::detect_face)): a face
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

mod fit;
mod rotation;

use crate::frame::SignedAxis;
use crate::mesh::{self, Mesh};
use fit::{
    coarse_fit, fine_fit, icp, ranked, share, subsample, symmetry, template, Points, Target,
};
pub use fit::{Similarity, FIT_TOL_MM};
use rotation::{about_front, angle_between, up_vector};
pub use rotation::{compose, rotate, rotation, rotation_angle, transpose, turn_about, turned};
use serde::{Deserialize, Serialize};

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

/// The smallest of the parts' shares.
pub fn weakest(regions: &[f64; 4]) -> f64 {
    regions.iter().copied().fold(1.0, f64::min)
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

#[cfg(test)]
mod tests {
    use super::fit::MAX_SCALE;
    use super::*;
    use crate::landmarks::LandmarkName;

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
