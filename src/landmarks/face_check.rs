//! The face check: a plausibility test run after cleaning and the frame,
//! before landmarking, so that a mesh that is not a face, or a face given
//! with a frame that contradicts it (nose not toward `front`, chin above
//! the eyes), is rejected with a reason instead of being landmarked.
//!
//! The mesh must measure what a face scan measures in millimetres (a
//! wrong `units` fails here). It is then seen from its declared front (+y
//! of the canonical frame, +z up) as a relief map: the front-most surface
//! height on a 2.5 mm grid, less its 15 mm local mean. The highest local
//! peak is the nose tip candidate, and must stand out as a nose tip does.
//! Around it, in the declared frame (a roll up to 25 degrees allowed), the
//! check also measures the left-right mirror correlation, the nose ridge
//! and the eye sockets above and below the tip and the surface around the
//! landmark places; these are reported, not tested: measured on every
//! face and non-face (docs/face-check.md), they do not yet separate the
//! two with a margin.
//!
//! With `[face_check] parts = true` (the default), a last test fits
//! an average face in any pose ([`crate::landmarks::pose`]) and asks
//! that its nose, eyes and mouth, refitted one by one, each lie on the
//! surface, and that the mesh mirrored about the fitted face's middle
//! lies on itself: a sphere, a bump or a blob of a head's size has a peak
//! but not the rest of a face, and a lumpy blob that offers a patch for
//! each part is not symmetric. A mesh too coarse for these tests (median
//! edge over 8 mm) is refused first. They also refuse about 1 % of the
//! held-out faces measured (docs/face-check.md).

use crate::mesh::{self, Mesh};
use serde::{Deserialize, Serialize};

/// Grid spacing of the relief maps (mm).
const CELL: f64 = 2.5;
/// Half the side of the relief map around a nose tip candidate (mm).
const HALF: f64 = 110.0;
/// Relief values are clipped to this (mm) in the mirror correlation, so
/// that a rim or a spike does not dominate it.
const CLIP: f64 = 15.0;
/// Largest roll of the face about the front axis searched (degrees).
const MAX_ROLL_DEG: f64 = 25.0;

/// `[face_check]` of a recipe.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaceCheckParams {
    /// Run the check (default true); false lets every mesh through.
    pub enabled: bool,
    /// Also fit an average face and test its parts and the mirror
    /// symmetry ([`check_face_with`]; default true; on the held-out faces
    /// measured it refuses about 1 %, docs/face-check.md).
    pub parts: bool,
}

impl Default for FaceCheckParams {
    fn default() -> Self {
        FaceCheckParams {
            enabled: true,
            parts: true,
        }
    }
}

/// The thresholds of the check (see docs/face-check.md for the measured
/// ranges they sit between).
pub mod limits {
    /// Smallest largest extent of the mesh (mm; the faces measured: 134 and up).
    pub const MIN_EXTENT: f64 = 100.0;
    /// Largest largest extent of the mesh (mm; the faces measured: 531 and down).
    pub const MAX_EXTENT: f64 = 1000.0;
    /// Smallest width (x extent, mm; the narrowest face measured: 119).
    pub const MIN_WIDTH: f64 = 70.0;
    /// Smallest relief of the front-most peak above its 15 mm surroundings
    /// (mm; the faces measured: 4.5 and up).
    pub const MIN_PROMINENCE: f64 = 2.5;
    /// Smallest share of each of an average face's nose, eyes and mouth
    /// that a local fit puts on the surface
    /// ([`crate::landmarks::pose::MIN_REGION_SHARE`]).
    pub const MIN_REGION_SHARE: f64 = crate::landmarks::pose::MIN_REGION_SHARE;
    /// Smallest share of the scan's face that lies on the surface when
    /// mirrored about the fitted face's middle
    /// ([`crate::landmarks::pose::MIN_SYMMETRY`]).
    pub const MIN_SYMMETRY: f64 = crate::landmarks::pose::MIN_SYMMETRY;
    /// Largest median edge (mm) of a mesh whose face parts are tested: the
    /// coarsest face measured (DemoFace_10K, as prepared) has 5.2 mm; a 502-vertex
    /// bottle of a head's height (10.2 mm) passed the parts before this
    /// limit (docs/face-check.md).
    pub const MAX_MEDIAN_EDGE_MM: f64 = 8.0;
}

/// What the check measured on the best nose tip candidate.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaceMeasures {
    /// Bounding box extents along x, y, z (mm).
    pub extent_mm: [f64; 3],
    /// The nose tip candidate (canonical frame, mm); None when no relief peak was found.
    pub tip: Option<[f64; 3]>,
    /// Relief of the tip above its surroundings (mm).
    pub prominence: f64,
    /// Best mirror correlation of the relief about a line through the tip.
    pub symmetry: f64,
    /// Roll of that line from the declared up (degrees, toward the subject's right).
    pub roll_deg: f64,
    /// Nose ridge 12.5-30 mm above the tip over the surface 12 mm aside (mm).
    pub ridge_above: f64,
    /// The same below the tip (mm).
    pub ridge_below: f64,
    /// Midline 25-35 mm above the tip over the surface 30 mm aside (the eye sockets, mm).
    pub eyes_above: f64,
    /// The same below the tip (mm).
    pub eyes_below: f64,
    /// Share of the landmark box around the tip with surface (or small holes).
    pub cover: f64,
    /// The average face's best fit ([`crate::landmarks::pose`]): the share
    /// of its points on the surface; None when the tests before it failed
    /// (it is not run) or no fit could be made.
    pub fit_share: Option<f64>,
    /// The share of its nose, right eye, left eye and mouth, each
    /// refitted on its own ([`crate::landmarks::pose::Pose::regions`]).
    pub fit_regions: Option<[f64; 4]>,
    /// The median edge length of the mesh (mm), measured with the face
    /// parts ([`limits::MAX_MEDIAN_EDGE_MM`]).
    pub median_edge_mm: Option<f64>,
    /// The mirror symmetry of the scan about that fit's middle
    /// ([`crate::landmarks::pose::Pose::symmetry`]).
    pub fit_symmetry: Option<f64>,
    /// That fit's scale, trimmed RMS (mm) and angle from the declared
    /// up (degrees).
    pub fit_scale: Option<f64>,
    /// See `fit_scale`.
    pub fit_rms_mm: Option<f64>,
    /// See `fit_scale`.
    pub fit_up_deg: Option<f64>,
}

/// The check's verdict.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaceCheck {
    /// What was measured.
    pub measures: FaceMeasures,
    /// Every failed test, as a sentence; empty when the mesh passes.
    pub problems: Vec<String>,
}

impl FaceCheck {
    /// Whether the mesh passes as a face in its declared frame.
    pub fn passed(&self) -> bool {
        self.problems.is_empty()
    }

    /// The reason for a rejection, one line (empty when it passed).
    pub fn reason(&self) -> String {
        if self.passed() {
            return String::new();
        }
        format!(
            "not a face in the declared frame (face check): {}; if it is a face, check the up and front axes (input.up/input.front, --up/--front) and the units, or turn the check off (face_check.enabled = false, --no-face-check)",
            self.problems.join("; ")
        )
    }
}

/// A relief map: the front-most surface height along `front` (+y), on a
/// square grid over (x, z) centred at `origin`.
#[derive(Debug, Clone)]
struct View {
    origin: [f64; 3],
    n: usize,
    /// Height along +y per cell, NaN where nothing is seen; row `j` is z.
    depth: Vec<f64>,
    /// Height above the local mean (high-pass).
    relief: Vec<f64>,
    /// Share of covered cells within 20 mm of each cell.
    cover: Vec<f64>,
}

/// Normalised separable box blur of `v` (NaN = missing) with radius `k`
/// cells; returns the blurred values (NaN where no covered cell is within
/// reach) and the covered share.
fn box_blur(v: &[f64], n: usize, k: usize) -> (Vec<f64>, Vec<f64>) {
    let mut s: Vec<f64> = v
        .iter()
        .map(|x| if x.is_nan() { 0.0 } else { *x })
        .collect();
    let mut m: Vec<f64> = v
        .iter()
        .map(|x| if x.is_nan() { 0.0 } else { 1.0 })
        .collect();
    let pass = |a: &mut Vec<f64>, horizontal: bool| {
        let mut out = vec![0.0; a.len()];
        for line in 0..n {
            let at = |t: usize| {
                if horizontal {
                    line * n + t
                } else {
                    t * n + line
                }
            };
            let mut acc = 0.0;
            for t in 0..=k.min(n - 1) {
                acc += a[at(t)];
            }
            for t in 0..n {
                out[at(t)] = acc;
                if t + k + 1 < n {
                    acc += a[at(t + k + 1)];
                }
                if t >= k {
                    acc -= a[at(t - k)];
                }
            }
        }
        *a = out;
    };
    for horizontal in [true, false] {
        pass(&mut s, horizontal);
        pass(&mut m, horizontal);
    }
    let w = ((2 * k + 1) * (2 * k + 1)) as f64;
    let blurred = s
        .iter()
        .zip(&m)
        .map(|(s, m)| if *m > 0.5 { s / m } else { f64::NAN })
        .collect();
    let share = m.iter().map(|m| m / w).collect();
    (blurred, share)
}

/// Fills each uncovered cell with at least 5 covered cells among its 8
/// neighbours with their mean (the gaps a coarse mesh's vertices leave).
fn fill_gaps(d: &mut [f64], n: usize) {
    let src = d.to_vec();
    for j in 1..n.saturating_sub(1) {
        for i in 1..n - 1 {
            if !src[j * n + i].is_nan() {
                continue;
            }
            let (mut s, mut c) = (0.0, 0);
            for dj in 0..3 {
                for di in 0..3 {
                    let v = src[(j + dj - 1) * n + (i + di - 1)];
                    if !v.is_nan() {
                        s += v;
                        c += 1;
                    }
                }
            }
            if c >= 5 {
                d[j * n + i] = s / c as f64;
            }
        }
    }
}

impl View {
    /// The relief map of `points` around `origin` (x, z), `half` mm to each side.
    fn new(points: &[[f64; 3]], origin: [f64; 3], half: f64) -> View {
        let n = (2.0 * half / CELL).round() as usize + 1;
        let c = (n / 2) as f64;
        let mut depth = vec![f64::NAN; n * n];
        for p in points {
            let i = ((p[0] - origin[0]) / CELL + c).round();
            let j = ((p[2] - origin[2]) / CELL + c).round();
            if !(i >= 0.0 && j >= 0.0 && i < n as f64 && j < n as f64) {
                continue;
            }
            let d = p[1] - origin[1];
            let cell = &mut depth[j as usize * n + i as usize];
            if cell.is_nan() || d > *cell {
                *cell = d;
            }
        }
        fill_gaps(&mut depth, n);
        // Two box passes of radius k: a tent of radius 2k (15 mm).
        let k = (7.5 / CELL).round() as usize;
        let (b1, _) = box_blur(&depth, n, k);
        let (b2, _) = box_blur(&b1, n, k);
        let relief = depth.iter().zip(&b2).map(|(d, b)| d - b).collect();
        let (_, cover) = box_blur(&depth, n, (20.0 / CELL).round() as usize);
        View {
            origin,
            n,
            depth,
            relief,
            cover,
        }
    }

    /// The cell of `(x, z)` mm from the centre.
    fn cell(&self, x: f64, z: f64) -> Option<usize> {
        let c = (self.n / 2) as f64;
        let i = (x / CELL + c).round();
        let j = (z / CELL + c).round();
        (i >= 0.0 && j >= 0.0 && i < self.n as f64 && j < self.n as f64)
            .then(|| j as usize * self.n + i as usize)
    }

    /// Grid coordinates (mm from the centre) of cell `k`.
    fn xz(&self, k: usize) -> (f64, f64) {
        let c = (self.n / 2) as f64;
        (
            ((k % self.n) as f64 - c) * CELL,
            ((k / self.n) as f64 - c) * CELL,
        )
    }

    /// The 3D point of covered cell `k`.
    fn point(&self, k: usize) -> [f64; 3] {
        let (x, z) = self.xz(k);
        mesh::add(self.origin, [x, self.depth[k], z])
    }

    fn depth_at(&self, x: f64, z: f64) -> Option<f64> {
        self.cell(x, z)
            .map(|k| self.depth[k])
            .filter(|h| h.is_finite())
    }

    fn relief_at(&self, x: f64, z: f64) -> Option<f64> {
        self.cell(x, z)
            .map(|k| self.relief[k])
            .filter(|h| h.is_finite())
    }

    /// Depth at face-frame `(x, y)` (x right, y up) when the face's up is
    /// rolled by `phi` (radians toward +x).
    fn depth_f(&self, phi: f64, x: f64, y: f64) -> Option<f64> {
        let (s, c) = phi.sin_cos();
        self.depth_at(x * c + y * s, -x * s + y * c)
    }

    /// Whether face-frame `(x, y)` is a hole (uncovered, but mostly
    /// surrounded by surface).
    fn hole_f(&self, phi: f64, x: f64, y: f64) -> bool {
        let (s, c) = phi.sin_cos();
        self.cell(x * c + y * s, -x * s + y * c)
            .is_some_and(|k| self.depth[k].is_nan() && self.cover[k] > 0.5)
    }
}

/// Every vertex, plus points on the triangles with an edge longer than
/// 0.9 cells, so that coarse meshes leave no gaps in a relief map.
fn cloud(mesh: &Mesh) -> Vec<[f64; 3]> {
    let mut pts: Vec<[f64; 3]> = mesh
        .positions
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    let limit = 0.9 * CELL;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let l = mesh::dist(a, b).max(mesh::dist(b, c)).max(mesh::dist(c, a));
        if !(l > limit) || !l.is_finite() {
            continue;
        }
        let s = (l / (0.6 * CELL)).ceil().min(64.0) as usize;
        for i in 0..s {
            for j in 0..(s - i) {
                if i == 0 && j == 0 {
                    continue;
                }
                let (u, v) = (i as f64 / s as f64, j as f64 / s as f64);
                let w = 1.0 - u - v;
                pts.push([
                    w * a[0] + u * b[0] + v * c[0],
                    w * a[1] + u * b[1] + v * c[1],
                    w * a[2] + u * b[2] + v * c[2],
                ]);
            }
        }
    }
    pts
}

/// Mirror correlation of the relief about the line through the centre
/// rolled by `phi`, over the disc of radius `r` mm.
fn mirror_corr(v: &View, phi: f64, r: f64) -> f64 {
    let (s, c) = phi.sin_cos();
    // The line's direction is (s, c) in (x, z); its normal m = (c, -s).
    let m = (c, -s);
    let steps = (r / CELL) as i64;
    let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for j in -steps..=steps {
        for i in -steps..=steps {
            let (x, y) = (i as f64 * CELL, j as f64 * CELL);
            if x * x + y * y > r * r {
                continue;
            }
            let d = x * m.0 + y * m.1;
            if d <= 0.0 {
                continue;
            }
            let (xm, ym) = (x - 2.0 * d * m.0, y - 2.0 * d * m.1);
            let (Some(a), Some(b)) = (v.relief_at(x, y), v.relief_at(xm, ym)) else {
                continue;
            };
            let (a, b) = (a.clamp(-CLIP, CLIP), b.clamp(-CLIP, CLIP));
            n += 1.0;
            sa += a;
            sb += b;
            saa += a * a;
            sbb += b * b;
            sab += a * b;
        }
    }
    if n < 20.0 {
        return 0.0;
    }
    let cov = sab / n - sa * sb / (n * n);
    let va = saa / n - sa * sa / (n * n);
    let vb = sbb / n - sb * sb / (n * n);
    if va > 1e-12 && vb > 1e-12 {
        cov / (va * vb).sqrt()
    } else {
        0.0
    }
}

/// The ridge of face row `y`: the largest depth within 6 mm of the
/// midline, with its x.
fn ridge(v: &View, phi: f64, y: f64) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for k in -2..=2 {
        let x = k as f64 * CELL;
        if let Some(d) = v.depth_f(phi, x, y) {
            if best.is_none_or(|b| d > b.1) {
                best = Some((x, d));
            }
        }
    }
    best
}

/// Mean over rows `ys` of the ridge's height above the surface `off` mm
/// to either side (a hole counts as `hole_depth` below the ridge); None
/// when fewer than half the rows have both sides.
fn prominence(v: &View, phi: f64, ys: &[f64], off: f64, hole_depth: f64) -> Option<f64> {
    let mut s = 0.0;
    let mut n = 0;
    for &y in ys {
        let Some((x0, d0)) = ridge(v, phi, y) else {
            continue;
        };
        let side = |x: f64| {
            v.depth_f(phi, x, y)
                .or_else(|| v.hole_f(phi, x, y).then_some(d0 - hole_depth))
        };
        if let (Some(a), Some(b)) = (side(x0 - off), side(x0 + off)) {
            s += d0 - 0.5 * (a + b);
            n += 1;
        }
    }
    (2 * n >= ys.len() && n > 0).then(|| s / n as f64)
}

fn rows(a: f64, b: f64) -> Vec<f64> {
    let n = ((b - a) / CELL).round() as usize;
    (0..=n).map(|k| a + k as f64 * CELL).collect()
}

/// Measures the candidate at the centre of `v`.
fn measure(v: &View, extent_mm: [f64; 3]) -> FaceMeasures {
    let steps = (MAX_ROLL_DEG / 5.0).round() as i64;
    let mut best = (0.0, f64::NEG_INFINITY);
    for k in -steps..=steps {
        let phi = (k as f64 * 5.0).to_radians();
        let c = mirror_corr(v, phi, 60.0);
        if c > best.1 {
            best = (phi, c);
        }
    }
    let phi = best.0;
    let above = rows(12.5, 30.0);
    let below: Vec<f64> = above.iter().map(|y| -y).collect();
    let eyes = rows(25.0, 35.0);
    let eyes_below: Vec<f64> = eyes.iter().map(|y| -y).collect();
    let (mut cn, mut ct) = (0, 0);
    for y in rows(-55.0, 50.0) {
        for x in rows(-50.0, 50.0) {
            ct += 1;
            if v.depth_f(phi, x, y).is_some() || v.hole_f(phi, x, y) {
                cn += 1;
            }
        }
    }
    let c = v.cell(0.0, 0.0).expect("the centre is on the grid");
    FaceMeasures {
        extent_mm,
        tip: Some(v.point(c)),
        prominence: v.relief[c],
        symmetry: best.1,
        roll_deg: phi.to_degrees(),
        ridge_above: prominence(v, phi, &above, 12.0, 15.0).unwrap_or(0.0),
        ridge_below: prominence(v, phi, &below, 12.0, 15.0).unwrap_or(0.0),
        eyes_above: prominence(v, phi, &eyes, 30.0, 40.0).unwrap_or(0.0),
        eyes_below: prominence(v, phi, &eyes_below, 30.0, 40.0).unwrap_or(0.0),
        cover: cn as f64 / ct as f64,
        ..Default::default()
    }
}

/// The failed tests of `m`, as sentences. Only the peak's prominence is
/// tested: the other measures are reported (docs/face-check.md) but do
/// not yet separate faces from non-faces with a margin.
fn problems(m: &FaceMeasures) -> Vec<String> {
    use limits::*;
    let mut p = Vec::new();
    if m.prominence < MIN_PROMINENCE {
        p.push(format!(
            "no nose-like peak faces the front axis (the highest stands {:.1} mm above its surroundings; a nose tip stands at least {MIN_PROMINENCE} mm)",
            m.prominence
        ));
    }
    p
}

/// The last tests. The mesh must be fine enough for them
/// ([`limits::MAX_MEDIAN_EDGE_MM`]). Then the average face fitted in any
/// pose ([`crate::landmarks::pose::estimate`]), its nose, eyes and mouth
/// refitted one by one, must put [`limits::MIN_REGION_SHARE`] of each
/// part on the surface: a sphere, a blob or a bump on a dome has a
/// nose-like peak but not the rest of a face. And the mesh mirrored about
/// that fit's middle must lie on itself ([`limits::MIN_SYMMETRY`]): a
/// lumpy blob can offer a patch for each part, but not symmetrically.
fn fit_average_face(mesh: &Mesh, c: &mut FaceCheck) {
    use crate::landmarks::pose;
    // The parts' 3 mm tolerance means nothing on a mesh whose vertices lie
    // several times farther apart: a tangent plane there matches anything
    // smooth.
    let edge = median_edge(mesh);
    c.measures.median_edge_mm = Some(edge);
    if edge > limits::MAX_MEDIAN_EDGE_MM {
        c.problems.push(format!(
            "it is too coarse to be checked or landmarked: its median edge is {edge:.1} mm (a face scan's is at most {} mm; the coarsest face measured here, DemoFace_10K, has 5.2 mm): remesh or subdivide it",
            limits::MAX_MEDIAN_EDGE_MM
        ));
        return;
    }
    let normals = mesh.vertex_normals();
    let fit = pose::estimate_with_mirror(mesh, &normals, &pose::front_tips(mesh), 45.0);
    let Some(fit) = fit else {
        c.problems
            .push("an average face could not be fitted to it (too few vertices)".into());
        return;
    };
    let m = &mut c.measures;
    m.fit_share = Some(fit.share);
    m.fit_scale = Some(fit.rigid.2);
    m.fit_rms_mm = Some(fit.rms_mm);
    m.fit_up_deg = Some(fit.up_deg);
    m.fit_regions = Some(fit.regions);
    m.fit_symmetry = fit.symmetry;
    let symmetry = fit.symmetry.unwrap_or(0.0);
    let missing: Vec<String> = pose::REGIONS
        .iter()
        .zip(fit.regions)
        .filter(|(_, s)| *s < limits::MIN_REGION_SHARE)
        .map(|(name, s)| format!("{name} {:.0} %", 100.0 * s))
        .collect();
    if !missing.is_empty() {
        c.problems.push(format!(
            "an average face fitted to it finds no face parts where a face has them: fitted one by one, its parts lie within {} mm of the surface by only {} (a face's: {:.0} % or more each)",
            pose::FIT_TOL_MM,
            missing.join(", "),
            100.0 * limits::MIN_REGION_SHARE
        ));
    }
    if symmetry < limits::MIN_SYMMETRY {
        c.problems.push(format!(
            "it is not mirror-symmetric about the middle of the average face fitted to it: mirrored about that plane, only {:.0} % of its face lies within {} mm of its surface (a face's: {:.0} % or more)",
            100.0 * symmetry,
            pose::FIT_TOL_MM,
            100.0 * limits::MIN_SYMMETRY
        ));
    }
}

/// The median length (mm) of the mesh's triangle edges (each triangle's
/// three, shared edges counted twice; 0 without triangles).
fn median_edge(mesh: &Mesh) -> f64 {
    let mut e: Vec<f64> = mesh
        .triangles
        .iter()
        .flat_map(|t| {
            [(0, 1), (1, 2), (2, 0)].map(|(a, b)| {
                mesh::dist(mesh.positions[t[a] as usize], mesh.positions[t[b] as usize])
            })
        })
        .filter(|d| d.is_finite())
        .collect();
    if e.is_empty() {
        return 0.0;
    }
    crate::stats::upper_median(&mut e)
}

/// Checks that `mesh` (canonical frame: +x the subject's right, +y toward
/// the viewer, +z up; mm) looks like a face in that frame. Deterministic;
/// with the face parts (this function tests them), 100 to 380 ms on a
/// 65,000-vertex scan on this machine, most of it the fit; without them
/// ([`check_face_with`]), tens of milliseconds.
pub fn check_face(mesh: &Mesh) -> FaceCheck {
    check_face_with(mesh, true)
}

/// [`check_face`], the face parts tested only when `parts`
/// (`[face_check] parts`).
pub fn check_face_with(mesh: &Mesh, parts: bool) -> FaceCheck {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &mesh.positions {
        for k in 0..3 {
            if p[k].is_finite() {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    let extent_mm = [0, 1, 2].map(|k| (hi[k] - lo[k]).max(0.0));
    let largest = extent_mm.iter().cloned().fold(0.0, f64::max);
    let mut measures = FaceMeasures {
        extent_mm,
        ..Default::default()
    };
    use limits::*;
    if !((MIN_EXTENT..=MAX_EXTENT).contains(&largest) && extent_mm[0] >= MIN_WIDTH) {
        return FaceCheck {
            measures,
            problems: vec![format!(
                "the mesh measures {:.1} x {:.1} x {:.1} mm (x, y, z); a face scan is {MIN_WIDTH} mm wide or more and {MIN_EXTENT} to {MAX_EXTENT} mm in its largest extent: check the units (input.units, --units)",
                extent_mm[0], extent_mm[1], extent_mm[2]
            )],
        };
    }
    let pts = cloud(mesh);
    // The whole front view, for the candidates.
    let centre = [0.5 * (lo[0] + hi[0]), hi[1], 0.5 * (lo[2] + hi[2])];
    let half = 0.5 * extent_mm[0].max(extent_mm[2]) + 2.0 * CELL;
    let all = View::new(&pts, centre, half);
    let mut peaks: Vec<(usize, f64)> = Vec::new();
    let r = (10.0 / CELL).round() as i64;
    let n = all.n as i64;
    for k in 0..all.relief.len() {
        let h = all.relief[k];
        if !h.is_finite() || all.cover[k] < 0.8 {
            continue;
        }
        let (i, j) = ((k as i64) % n, (k as i64) / n);
        let mut top = true;
        'scan: for dj in -r..=r {
            for di in -r..=r {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= n || b >= n || (di == 0 && dj == 0) {
                    continue;
                }
                let o = all.relief[(b * n + a) as usize];
                // Ties go to the lower index, so that a flat top yields one peak.
                if o > h || (o == h && ((b * n + a) as usize) < k) {
                    top = false;
                    break 'scan;
                }
            }
        }
        if top {
            peaks.push((k, h));
        }
    }
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let best = peaks.first().map(|(k, _)| {
        let v = View::new(&pts, all.point(*k), HALF);
        let m = measure(&v, extent_mm);
        let mut c = FaceCheck {
            problems: problems(&m),
            measures: m,
        };
        if parts && c.problems.is_empty() {
            fit_average_face(mesh, &mut c);
        }
        c
    });
    best.unwrap_or_else(|| {
        measures.tip = None;
        FaceCheck {
            measures,
            problems: vec![
                "no surface faces the front axis with a peak on it (is the front axis right?)"
                    .to_string(),
            ],
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_head_sized_sphere_has_a_peak_but_no_face_parts() {
        let s = crate::geometry::primitives::icosphere(5, 100.0);
        let c = check_face(&s);
        assert!(!c.passed());
        assert!(c.reason().contains("no face parts"), "{}", c.reason());
        let parts = c.measures.fit_regions.expect("the parts were fitted");
        assert!(parts[0] < limits::MIN_REGION_SHARE, "{parts:?}");
        // Without the parts test only the size and the peak are tested,
        // and a sphere's front passes those.
        let c = check_face_with(&s, false);
        assert!(c.passed(), "{}", c.reason());
        assert_eq!(c.measures.fit_regions, None);
    }

    #[test]
    fn a_face_sampled_too_coarsely_is_refused_as_such() {
        let id = crate::synth::face::Identity::mean();
        let (m, _) = crate::synth::face::sample_grid(&id, 400);
        let c = check_face(&m);
        let edge = c
            .measures
            .median_edge_mm
            .expect("the resolution was measured");
        assert!(edge > limits::MAX_MEDIAN_EDGE_MM, "{edge}");
        assert!(c.reason().contains("too coarse"), "{}", c.reason());
        assert_eq!(c.measures.fit_regions, None, "no parts fitted");
        // Finer, the same face passes, well within the limit.
        let (m, _) = crate::synth::face::sample_grid(&id, 30_000);
        let c = check_face(&m);
        assert!(c.passed(), "{}", c.reason());
        assert!(c.measures.median_edge_mm.unwrap() < 2.0);
    }

    #[test]
    fn a_symmetric_face_is_symmetric_and_a_lopsided_one_is_not() {
        // The synthetic mean face is mirror-symmetric by construction.
        let id = crate::synth::face::Identity::mean();
        let (m, _) = crate::synth::face::sample_grid(&id, 30_000);
        let c = check_face(&m);
        assert!(c.passed(), "{}", c.reason());
        let sym = c.measures.fit_symmetry.expect("the face was fitted");
        assert!(sym > 0.97, "{sym}");
        // The same face with its right half pushed 15 mm forward beyond
        // 15 mm from the middle (a step no face has): its mirror misses.
        let mut lop = m.clone();
        for p in &mut lop.positions {
            if p[0] > 15.0 {
                p[1] += 15.0 * ((p[0] - 15.0) / 10.0).min(1.0);
            }
        }
        let c = check_face(&lop);
        let sym = c.measures.fit_symmetry.expect("the face was fitted");
        assert!(sym < limits::MIN_SYMMETRY, "{sym}: {}", c.reason());
        assert!(c.reason().contains("mirror-symmetric"), "{}", c.reason());
    }

    #[test]
    fn the_parts_key_reads_from_a_recipe_and_defaults_on() {
        let p: FaceCheckParams = toml::from_str("parts = false").unwrap();
        assert!(p.enabled && !p.parts);
        assert!(FaceCheckParams::default().parts);
        assert_eq!(
            toml::from_str::<FaceCheckParams>("").unwrap(),
            FaceCheckParams::default()
        );
        assert!(toml::from_str::<FaceCheckParams>("part = false").is_err());
    }
}
