//! Quality gates: the checks a registered face passes before it is
//! published (`[gates]` in the recipe, `schemas/recipe.md`).
//!
//! A registration can finish without an error and still be worthless: the
//! landmarks all at one point (every vertex collapses onto it), on a line
//! (the face collapses onto it), a million millimetres away or on a scan
//! shifted by a metre (every ray misses), left and right swapped (a mirrored
//! face that fits the surface well), or a reference so large that the
//! spline overflows (NaN vertices). The gates measure each of these and
//! the face is rejected, with the gate and its value in the reason, when
//! one fails. They come in two groups:
//!
//! - [`LandmarkGates`], on the landmark pairs the spline will use, before
//!   it runs ([`landmark_gates`]): the scan landmarks' spread against the
//!   reference's, how far from flat (collinear, coplanar) and which way
//!   round (mirrored or not) the best affine map between the two
//!   configurations is, and how far the scan landmarks lie from the scan;
//! - [`ShapeGates`], on the registered face ([`shape_gates`]): non-finite
//!   vertices, the share of reference vertices that found the scan and
//!   of the rays that hit it, the face's size, area and handedness against
//!   the reference after a similarity alignment, the share of flipped or
//!   collapsed triangles, and the final distance to the scan.
//!
//! Metrics are computed without thresholds and kept with the face (in the
//! cache and in `faces.parquet`); [`check`] compares them with a
//! [`GateParams`], so changing a threshold re-judges the faces without
//! registering them again. A metric that does not apply (the affine map of
//! fewer than 4 landmarks, the rays of a registration without ICP
//! iterations) is `None` and passes; a metric that is NaN fails.
//!
//! The default thresholds were chosen from the metrics of every face of
//! the demo, `synth150` and `sfm` corpora against the broken cases above;
//! `schemas/recipe.md` gives each default, the range over the good faces
//! and the value on the broken ones.

use crate::geometry::spatial::SurfaceIndex;
use crate::mesh;
use nalgebra::{Matrix3, SVD};
use serde::{Deserialize, Serialize};

/// The thresholds (`[gates]`). Every gate is on by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateParams {
    /// Apply the gates (false: measure and record them, reject nothing).
    pub enabled: bool,
    /// Least RMS spread of the scan's landmarks about their centroid, as a
    /// share of the reference's (coincident landmarks: 0).
    pub min_landmark_scale: f64,
    /// Largest such ratio.
    pub max_landmark_scale: f64,
    /// Least ratio of the smallest to the largest singular value of the
    /// best affine map from the reference's landmarks to the scan's
    /// (collinear or coplanar scan landmarks: 0).
    pub min_landmark_flatness: f64,
    /// Largest distance (mm) from a scan landmark to the scan surface.
    pub max_landmark_off_scan_mm: f64,
    /// Least share of the reference's vertices that found the scan: their
    /// final closest point lies on the scan (not on its border) within
    /// [`FOUND_MM`].
    pub min_coverage: f64,
    /// Least share of the ICP's rays that hit the scan and were accepted.
    pub min_ray_hit_share: f64,
    /// Least size of the registered face against the reference's (the
    /// scale of the best similarity from the reference onto it).
    pub min_scale: f64,
    /// Largest such scale.
    pub max_scale: f64,
    /// Least surface area of the registered face over the reference's.
    pub min_area_ratio: f64,
    /// Largest such ratio.
    pub max_area_ratio: f64,
    /// Largest share of the triangles that are flipped (their normal
    /// against the reference's after the similarity alignment) or
    /// collapsed (area below a thousandth of the reference triangle's).
    pub max_flipped_share: f64,
    /// Largest final mean distance (mm) from the registered vertices over
    /// the scan to the scan surface.
    pub max_distance_mean_mm: f64,
}

impl Default for GateParams {
    fn default() -> Self {
        GateParams {
            enabled: true,
            min_landmark_scale: 0.5,
            max_landmark_scale: 2.0,
            min_landmark_flatness: 0.15,
            max_landmark_off_scan_mm: 15.0,
            min_coverage: 0.3,
            min_ray_hit_share: 0.3,
            min_scale: 0.6,
            max_scale: 1.6,
            min_area_ratio: 0.4,
            max_area_ratio: 2.5,
            max_flipped_share: 0.05,
            max_distance_mean_mm: 3.0,
        }
    }
}

impl GateParams {
    /// Checks the thresholds; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        let finite_pos = [
            ("min_landmark_scale", self.min_landmark_scale),
            ("max_landmark_scale", self.max_landmark_scale),
            ("max_landmark_off_scan_mm", self.max_landmark_off_scan_mm),
            ("min_scale", self.min_scale),
            ("max_scale", self.max_scale),
            ("min_area_ratio", self.min_area_ratio),
            ("max_area_ratio", self.max_area_ratio),
            ("max_distance_mean_mm", self.max_distance_mean_mm),
        ];
        for (k, v) in finite_pos {
            if !(v.is_finite() && v >= 0.0) {
                return Err(crate::Error::setting(
                    "gates",
                    format!("gates.{k} must be a finite value >= 0, not {v}"),
                ));
            }
        }
        let shares = [
            ("min_landmark_flatness", self.min_landmark_flatness),
            ("min_coverage", self.min_coverage),
            ("min_ray_hit_share", self.min_ray_hit_share),
            ("max_flipped_share", self.max_flipped_share),
        ];
        for (k, v) in shares {
            if !(0.0..=1.0).contains(&v) {
                return Err(crate::Error::setting(
                    "gates",
                    format!("gates.{k} must be in [0, 1], not {v}"),
                ));
            }
        }
        for (lo, hi, a, b) in [
            (
                "min_landmark_scale",
                "max_landmark_scale",
                self.min_landmark_scale,
                self.max_landmark_scale,
            ),
            ("min_scale", "max_scale", self.min_scale, self.max_scale),
            (
                "min_area_ratio",
                "max_area_ratio",
                self.min_area_ratio,
                self.max_area_ratio,
            ),
        ] {
            if a > b {
                return Err(crate::Error::setting(
                    "gates",
                    format!("gates.{lo} = {a} is above gates.{hi} = {b}; give {lo} <= {hi}"),
                ));
            }
        }
        Ok(())
    }
}

/// The landmark configuration of one face against the reference's,
/// measured before the spline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandmarkGates {
    /// Landmark pairs measured (the ones the spline uses).
    pub landmarks: u32,
    /// RMS spread of the scan landmarks about their centroid over the
    /// reference landmarks' (0 when they coincide).
    pub scale: f64,
    /// Smallest over largest singular value of the best affine map from
    /// the reference landmarks onto the scan's (0: collinear or coplanar);
    /// `None` with fewer than 4 pairs or reference landmarks too flat to
    /// tell.
    pub flatness: Option<f64>,
    /// Sign of that map's determinant: +1 the same handedness as the
    /// reference, -1 mirrored (left and right swapped), 0 singular.
    pub handedness: Option<f64>,
    /// Largest distance from a scan landmark to the scan surface (mm).
    pub off_scan_mm: f64,
}

/// The registered face, measured after the registration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShapeGates {
    /// Vertices with a non-finite coordinate.
    pub nonfinite_vertices: u32,
    /// Share of the reference's vertices that found the scan (closest
    /// point not on a border triangle, within [`FOUND_MM`]).
    pub coverage: f64,
    /// Share of the ICP's rays (vertices times iterations) that hit the
    /// scan and were accepted; `None` without ICP iterations.
    pub ray_hit_share: Option<f64>,
    /// Scale of the best similarity from the reference onto the face.
    pub scale: f64,
    /// Surface area of the face over the reference's.
    pub area_ratio: f64,
    /// Share of triangles flipped or collapsed against the reference.
    pub flipped_share: f64,
    /// Sign of the determinant of the best affine map from the reference's
    /// vertices onto the face's (-1: a mirrored face); `None` when the
    /// reference is too flat to tell.
    pub handedness: Option<f64>,
    /// Final mean distance to the scan over the vertices over the scan
    /// (mm; NaN when there are none).
    pub distance_mean_mm: f64,
}

/// Every gate metric of a face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GateMetrics {
    /// The landmark configuration.
    pub landmarks: LandmarkGates,
    /// The registered face (`None` when the landmarks failed their gates
    /// and nothing was registered).
    pub shape: Option<ShapeGates>,
}

/// A registered vertex "found the scan" when its closest scan point lies
/// off the scan's border and within this distance (mm; the default ICP's
/// `max_distance_mm`): the coverage gate counts these.
pub const FOUND_MM: f64 = 10.0;

/// Reference landmarks flatter than this (smallest over largest singular
/// value of their centred coordinates) leave the affine map's flatness and
/// handedness undetermined: those two gates then do not apply.
const MIN_REFERENCE_FLATNESS: f64 = 0.05;

/// The singular values (descending) of a finite 3x3 matrix; `None` when
/// it is not finite or the iteration does not converge (it is bounded).
fn singular_values(m: &Matrix3<f64>) -> Option<[f64; 3]> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = SVD::try_new(*m, false, false, f64::EPSILON, 1000)?;
    let s = svd.singular_values;
    let mut v = [s[0], s[1], s[2]];
    v.sort_by(|a, b| b.total_cmp(a));
    Some(v)
}

fn rms_spread(p: &[[f64; 3]]) -> f64 {
    let c = mesh::centroid(p);
    (p.iter()
        .map(|q| {
            let d = mesh::sub(*q, c);
            mesh::dot(d, d)
        })
        .sum::<f64>()
        / p.len().max(1) as f64)
        .sqrt()
}

/// The linear part of the least-squares affine map `dst ≈ A src + t`;
/// `None` when the source points are too flat to determine it or the
/// input is not finite.
fn affine_linear(src: &[[f64; 3]], dst: &[[f64; 3]]) -> Option<Matrix3<f64>> {
    if src.len() < 4 || src.len() != dst.len() {
        return None;
    }
    let (cs, cd) = (mesh::centroid(src), mesh::centroid(dst));
    let mut sxx = Matrix3::<f64>::zeros();
    let mut syx = Matrix3::<f64>::zeros();
    for (a, b) in src.iter().zip(dst) {
        let (a, b) = (mesh::sub(*a, cs), mesh::sub(*b, cd));
        for r in 0..3 {
            for c in 0..3 {
                sxx[(r, c)] += a[r] * a[c];
                syx[(r, c)] += b[r] * a[c];
            }
        }
    }
    if !sxx.iter().chain(syx.iter()).all(|v| v.is_finite()) {
        return None;
    }
    // The source's own flatness: sqrt of the eigenvalue ratio of its scatter.
    let s = singular_values(&sxx)?;
    if !(s[0] > 0.0) || (s[2] / s[0]).sqrt() < MIN_REFERENCE_FLATNESS {
        return None;
    }
    let inv = sxx.try_inverse()?;
    Some(syx * inv)
}

/// The landmark gates of the pairs `src` (reference) and `dst` (scan,
/// on the surface indexed by `scan`), in the canonical frame, mm.
pub fn landmark_gates(src: &[[f64; 3]], dst: &[[f64; 3]], scan: &SurfaceIndex) -> LandmarkGates {
    let finite = src.iter().chain(dst).flatten().all(|v| v.is_finite());
    let rs = rms_spread(src);
    let scale = if finite && rs > 0.0 {
        rms_spread(dst) / rs
    } else {
        f64::NAN
    };
    let (flatness, handedness) = match affine_linear(src, dst) {
        Some(a) => match singular_values(&a) {
            Some(s) => {
                let flat = if s[0] > 0.0 { s[2] / s[0] } else { 0.0 };
                let det = a.determinant();
                let sign = if flat == 0.0 || det == 0.0 {
                    0.0
                } else {
                    det.signum()
                };
                (Some(flat), Some(sign))
            }
            None => (Some(f64::NAN), Some(f64::NAN)),
        },
        None if finite => (None, None),
        None => (Some(f64::NAN), Some(f64::NAN)),
    };
    let off_scan_mm = if finite {
        dst.iter()
            .map(|p| scan.closest(*p).t)
            .fold(
                0.0,
                |a: f64, b| if b.is_nan() { f64::NAN } else { a.max(b) },
            )
    } else {
        f64::NAN
    };
    LandmarkGates {
        landmarks: src.len() as u32,
        scale,
        flatness,
        handedness,
        off_scan_mm,
    }
}

/// The inputs of [`shape_gates`].
pub struct ShapeInput<'a> {
    /// The reference's vertices.
    pub reference: &'a [[f64; 3]],
    /// The reference's triangles (shared by the registered face).
    pub triangles: &'a [[u32; 3]],
    /// The registered vertices.
    pub registered: &'a [[f64; 3]],
    /// Per registered vertex, its final distance to the scan (`None`:
    /// beyond the scan's border).
    pub distance: &'a [Option<f64>],
    /// Accepted ray hits summed over the ICP iterations.
    pub ray_hits: u64,
    /// ICP iterations run.
    pub icp_iterations: u32,
}

fn tri_normal(p: &[[f64; 3]], t: &[u32; 3]) -> [f64; 3] {
    let [a, b, c] = t.map(|v| p[v as usize]);
    mesh::cross(mesh::sub(b, a), mesh::sub(c, a))
}

/// The shape gates of a registered face.
pub fn shape_gates(i: &ShapeInput) -> ShapeGates {
    let n = i.registered.len();
    let nonfinite_vertices = i
        .registered
        .iter()
        .filter(|p| !p.iter().all(|c| c.is_finite()))
        .count() as u32;
    let finite = nonfinite_vertices == 0;
    let over: Vec<f64> = i.distance.iter().flatten().copied().collect();
    let found = over.iter().filter(|d| **d <= FOUND_MM).count();
    let coverage = found as f64 / n.max(1) as f64;
    let distance_mean_mm = if over.is_empty() {
        f64::NAN
    } else {
        over.iter().sum::<f64>() / over.len() as f64
    };
    let ray_hit_share = (i.icp_iterations > 0)
        .then(|| i.ray_hits as f64 / (n.max(1) as f64 * i.icp_iterations as f64));
    // The similarity from the reference onto the face (guarded: the
    // fit's SVD is not given non-finite input).
    let sim = if finite {
        crate::geometry::tps::umeyama(i.reference, i.registered, None).ok()
    } else {
        None
    };
    let (scale, rotation) = match &sim {
        Some((rows, _)) => {
            let m = Matrix3::from_fn(|r, c| rows[r][c]);
            let s = m.determinant().abs().cbrt();
            (s, if s > 0.0 { Some(m / s) } else { None })
        }
        None if finite => (0.0, None),
        None => (f64::NAN, None),
    };
    let (mut area_ref, mut area_reg, mut bad, mut counted) = (0.0, 0.0, 0usize, 0usize);
    for t in i.triangles {
        let nr = tri_normal(i.reference, t);
        let ng = tri_normal(i.registered, t);
        let (ar, ag) = (mesh::norm(nr), mesh::norm(ng));
        area_ref += 0.5 * ar;
        area_reg += 0.5 * ag;
        if !(ar > 0.0) {
            continue;
        }
        counted += 1;
        let flipped = match &rotation {
            Some(r) => {
                let v = r * nalgebra::Vector3::new(nr[0], nr[1], nr[2]);
                mesh::dot([v[0], v[1], v[2]], ng) < 0.0
            }
            None => true,
        };
        let collapsed = !(ag >= 1e-3 * ar * scale * scale);
        if flipped || collapsed {
            bad += 1;
        }
    }
    let area_ratio = if area_ref > 0.0 {
        area_reg / area_ref
    } else {
        f64::NAN
    };
    let flipped_share = if finite {
        bad as f64 / counted.max(1) as f64
    } else {
        f64::NAN
    };
    let handedness = if finite {
        affine_linear(i.reference, i.registered).map(|a| {
            let d = a.determinant();
            if d == 0.0 {
                0.0
            } else {
                d.signum()
            }
        })
    } else {
        Some(f64::NAN)
    };
    ShapeGates {
        nonfinite_vertices,
        coverage,
        ray_hit_share,
        scale,
        area_ratio,
        flipped_share,
        handedness,
        distance_mean_mm,
    }
}

fn pct(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

/// The gates `m` fails under `p`, each as `gates.<key>: what was measured
/// against the threshold, and what it usually means`; empty when it
/// passes (or when `p.enabled` is false).
pub fn check(m: &GateMetrics, p: &GateParams) -> Vec<String> {
    let mut out = Vec::new();
    if !p.enabled {
        return out;
    }
    let l = &m.landmarks;
    if !(l.scale >= p.min_landmark_scale) {
        out.push(format!(
            "gates.min_landmark_scale: the scan's {} landmarks spread {:.3} times as far as the reference's (at least {} required): they coincide or nearly so; check the landmark file",
            l.landmarks, l.scale, p.min_landmark_scale
        ));
    } else if !(l.scale <= p.max_landmark_scale) {
        out.push(format!(
            "gates.max_landmark_scale: the scan's landmarks spread {:.3} times as far as the reference's (at most {} allowed); check the landmark file's units and the scan's",
            l.scale, p.max_landmark_scale
        ));
    }
    if let Some(f) = l.flatness {
        if !(f >= p.min_landmark_flatness) {
            out.push(format!(
                "gates.min_landmark_flatness: the scan's landmarks lie on a line or a plane (the best affine map from the reference's has singular value ratio {f:.4}, at least {} required); check the landmark file",
                p.min_landmark_flatness
            ));
        }
    }
    if let Some(h) = l.handedness {
        if !(h > 0.0) && l.flatness.is_some_and(|f| f >= p.min_landmark_flatness) {
            out.push(
                "gates.landmark handedness: the scan's landmarks are a mirror image of the reference's (left and right swapped?); the right-hand landmarks must lie toward +x, the subject's right, in the canonical frame".to_string(),
            );
        }
    }
    if !(l.off_scan_mm <= p.max_landmark_off_scan_mm) {
        out.push(format!(
            "gates.max_landmark_off_scan_mm: a landmark lies {:.1} mm from the scan surface (at most {} mm allowed); check that the landmark file belongs to this scan and is in its frame and units",
            l.off_scan_mm, p.max_landmark_off_scan_mm
        ));
    }
    let Some(s) = &m.shape else { return out };
    if s.nonfinite_vertices > 0 {
        out.push(format!(
            "gates.finite: {} registered vertices have non-finite coordinates (the spline overflowed: check the reference's and the scan's units and coordinates)",
            s.nonfinite_vertices
        ));
    }
    if !(s.coverage >= p.min_coverage) {
        out.push(format!(
            "gates.min_coverage: {} of the reference's vertices found the scan within {FOUND_MM} mm (at least {} required): the registered face missed the scan",
            pct(s.coverage),
            pct(p.min_coverage)
        ));
    }
    if let Some(r) = s.ray_hit_share {
        if !(r >= p.min_ray_hit_share) {
            out.push(format!(
                "gates.min_ray_hit_share: {} of the ICP's rays hit the scan (at least {} required)",
                pct(r),
                pct(p.min_ray_hit_share)
            ));
        }
    }
    if !(s.scale >= p.min_scale && s.scale <= p.max_scale) {
        out.push(format!(
            "gates.min_scale/max_scale: the registered face is {:.3} times the reference's size (allowed {} to {}): it collapsed or exploded",
            s.scale, p.min_scale, p.max_scale
        ));
    }
    if !(s.area_ratio >= p.min_area_ratio && s.area_ratio <= p.max_area_ratio) {
        out.push(format!(
            "gates.min_area_ratio/max_area_ratio: the registered face has {:.3} times the reference's area (allowed {} to {})",
            s.area_ratio, p.min_area_ratio, p.max_area_ratio
        ));
    }
    if !(s.flipped_share <= p.max_flipped_share) {
        out.push(format!(
            "gates.max_flipped_share: {} of the triangles are flipped or collapsed (at most {} allowed)",
            pct(s.flipped_share),
            pct(p.max_flipped_share)
        ));
    }
    if s.handedness.is_some_and(|h| !(h > 0.0)) {
        out.push(
            "gates.handedness: the registered face is a mirror image of the reference (left and right swapped)".to_string(),
        );
    }
    if !(s.distance_mean_mm <= p.max_distance_mean_mm) {
        out.push(format!(
            "gates.max_distance_mean_mm: the registered vertices lie {} from the scan on average (at most {} mm allowed)",
            if s.distance_mean_mm.is_nan() {
                "at an unknown distance (none lies over the scan)".to_string()
            } else {
                format!("{:.3} mm", s.distance_mean_mm)
            },
            p.max_distance_mean_mm
        ));
    }
    out
}

/// The short names of the gates that [`check`] reports (the text before
/// the first colon), for the `gates_failed` column.
pub fn failed_names(failures: &[String]) -> String {
    failures
        .iter()
        .map(|f| {
            f.split(':')
                .next()
                .unwrap_or("")
                .trim_start_matches("gates.")
        })
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{LandmarkName, Landmarks};
    use crate::mesh::Mesh;
    use crate::register::{register, Reference, RegisterParams};

    /// A bumpy open patch z = f(x, y), 100 mm square, on an n x n grid.
    fn patch(n: usize, shift: [f64; 3]) -> Mesh {
        let mut pos = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let x = -50.0 + 100.0 * i as f64 / (n - 1) as f64;
                let y = -50.0 + 100.0 * j as f64 / (n - 1) as f64;
                let z = 20.0 * (-(x * x + y * y) / 800.0).exp() + 3.0 * (x / 30.0).sin();
                pos.push(mesh::add([x, y, z], shift));
            }
        }
        let mut tri = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                let (b, c) = (a + 1, a + n as u32);
                tri.push([a, b, c + 1]);
                tri.push([a, c + 1, c]);
            }
        }
        Mesh::new(pos, tri)
    }

    /// Six landmarks of the patch: four near the corners, the bump's top
    /// and one on an edge (not coplanar).
    fn landmarks(m: &Mesh, n: usize) -> Landmarks {
        let at = |i: usize, j: usize| m.positions[j * n + i];
        let mut l = Landmarks::new();
        let picks = [
            (2, 2),
            (n - 3, 2),
            (2, n - 3),
            (n - 3, n - 3),
            (n / 2, n / 2),
            (n / 2, 3),
        ];
        for (k, &(i, j)) in picks.iter().enumerate() {
            l.insert(LandmarkName::ALL[k], at(i, j));
        }
        l
    }

    struct Case {
        reference: Reference,
        n: usize,
    }

    fn case() -> Case {
        let n = 31;
        let m = patch(n, [0.0; 3]);
        let l = landmarks(&m, n);
        Case {
            reference: Reference::new(m, l, 100).unwrap(),
            n,
        }
    }

    /// Every gate metric of registering the case's reference onto `scan`
    /// with `scan_landmarks` (the landmark gates measured, never enforced).
    fn metrics(c: &Case, scan: &Mesh, scan_landmarks: &Landmarks) -> GateMetrics {
        let index = SurfaceIndex::new(scan).unwrap();
        let names = c.reference.landmarks.shared_names(scan_landmarks);
        let src: Vec<_> = names
            .iter()
            .map(|n| c.reference.landmarks.get(*n).unwrap())
            .collect();
        let dst: Vec<_> = names
            .iter()
            .map(|n| scan_landmarks.get(*n).unwrap())
            .collect();
        let landmarks = landmark_gates(&src, &dst, &index);
        let shape = register(
            &c.reference,
            &index,
            scan_landmarks,
            &RegisterParams::default(),
        )
        .ok()
        .map(|r| {
            let x = r.positions();
            let distance = crate::measure::vertex_distances(x, &index);
            shape_gates(&ShapeInput {
                reference: &c.reference.mesh.positions,
                triangles: &c.reference.mesh.triangles,
                registered: x,
                distance: &distance,
                ray_hits: r.rays.iter().map(|r| u64::from(r.ray_hits)).sum(),
                icp_iterations: r.rays.len() as u32,
            })
        });
        GateMetrics { landmarks, shape }
    }

    fn names(m: &GateMetrics) -> String {
        failed_names(&check(m, &GateParams::default()))
    }

    #[test]
    fn a_good_registration_passes_every_gate() {
        let c = case();
        // The scan: the same surface sampled more finely, its landmarks
        // moved a little along it.
        let scan = patch(45, [0.0; 3]);
        let lm = c.reference.landmarks.map(|p| {
            let q = [p[0] + 1.0, p[1] - 0.5, p[2]];
            SurfaceIndex::new(&scan).unwrap().closest(q).point
        });
        let m = metrics(&c, &scan, &lm);
        assert_eq!(
            check(&m, &GateParams::default()),
            Vec::<String>::new(),
            "{m:?}"
        );
        let l = m.landmarks;
        assert!((l.scale - 1.0).abs() < 0.05, "{l:?}");
        assert!(
            l.flatness.unwrap() > 0.8 && l.handedness == Some(1.0),
            "{l:?}"
        );
        let s = m.shape.unwrap();
        assert_eq!(s.nonfinite_vertices, 0);
        assert!(s.coverage > 0.8 && s.ray_hit_share.unwrap() > 0.8, "{s:?}");
        assert!(
            (s.scale - 1.0).abs() < 0.05 && (s.area_ratio - 1.0).abs() < 0.1,
            "{s:?}"
        );
        assert!(s.flipped_share < 0.01 && s.handedness == Some(1.0), "{s:?}");
        assert!(s.distance_mean_mm < 0.5, "{s:?}");
    }

    #[test]
    fn coincident_landmarks_are_rejected() {
        let c = case();
        let scan = patch(45, [0.0; 3]);
        let p = c.reference.landmarks.get(LandmarkName::ALL[4]).unwrap();
        let lm = c.reference.landmarks.map(|_| p);
        let m = metrics(&c, &scan, &lm);
        assert_eq!(m.landmarks.scale, 0.0);
        assert!(names(&m).contains("min_landmark_scale"), "{}", names(&m));
    }

    #[test]
    fn collinear_landmarks_are_rejected() {
        let c = case();
        let scan = patch(45, [0.0; 3]);
        // Each landmark moved onto the line x = y (on the surface).
        let idx = SurfaceIndex::new(&scan).unwrap();
        let lm = c.reference.landmarks.map(|p| {
            let t = 0.5 * (p[0] + p[1]);
            let q = idx.closest([t, t, 0.0]).point;
            [t, t, q[2]]
        });
        let m = metrics(&c, &scan, &lm);
        assert!(m.landmarks.flatness.unwrap() < 0.05, "{:?}", m.landmarks);
        assert!(names(&m).contains("min_landmark_flatness"), "{}", names(&m));
    }

    #[test]
    fn left_and_right_swapped_is_rejected() {
        let c = case();
        // A mirror-symmetric scan, its landmarks mirrored in x: each name
        // now marks the point on the other side.
        let n = c.n;
        let mut scan = patch(n, [0.0; 3]);
        for p in &mut scan.positions {
            p[2] = 20.0 * (-(p[0] * p[0] + p[1] * p[1]) / 800.0).exp();
        }
        let idx = SurfaceIndex::new(&scan).unwrap();
        let lm = c
            .reference
            .landmarks
            .map(|p| idx.closest([-p[0], p[1], p[2]]).point);
        let m = metrics(&c, &scan, &lm);
        assert_eq!(m.landmarks.handedness, Some(-1.0), "{:?}", m.landmarks);
        assert!(names(&m).contains("landmark handedness"), "{}", names(&m));
    }

    #[test]
    fn landmarks_off_the_scan_and_a_shifted_scan_are_rejected() {
        let c = case();
        let scan = patch(45, [0.0; 3]);
        let far = c.reference.landmarks.map(|p| mesh::add(p, [1e6, 0.0, 0.0]));
        let m = metrics(&c, &scan, &far);
        assert!(m.landmarks.off_scan_mm > 1e5);
        assert!(
            names(&m).contains("max_landmark_off_scan_mm"),
            "{}",
            names(&m)
        );
        // The scan a metre away, its landmarks where they were: every ray
        // misses, no vertex found the scan, and the distance says so.
        let shifted = patch(45, [0.0, 0.0, 1000.0]);
        let m = metrics(&c, &shifted, &c.reference.landmarks);
        let s = m.shape.unwrap();
        assert_eq!(s.coverage, 0.0, "{s:?}");
        assert!(s.distance_mean_mm > 900.0, "{s:?}");
        let f = names(&m);
        for g in [
            "max_landmark_off_scan_mm",
            "min_coverage",
            "min_ray_hit_share",
            "max_distance_mean_mm",
        ] {
            assert!(f.contains(g), "{g} not in {f}");
        }
        let text = check(&m, &GateParams::default()).join("\n");
        assert!(
            text.contains("989.9") && !text.contains(" 0.000 mm"),
            "{text}"
        );
    }

    #[test]
    fn non_finite_or_collapsed_faces_are_rejected() {
        let c = case();
        let r = &c.reference.mesh;
        let dist = vec![Some(0.1); r.n_vertices()];
        let input = |x: &[[f64; 3]]| {
            shape_gates(&ShapeInput {
                reference: &r.positions,
                triangles: &r.triangles,
                registered: x,
                distance: &dist,
                ray_hits: 0,
                icp_iterations: 0,
            })
        };
        let gates_of = |s: ShapeGates| GateMetrics {
            landmarks: LandmarkGates {
                landmarks: 6,
                scale: 1.0,
                flatness: Some(1.0),
                handedness: Some(1.0),
                off_scan_mm: 0.0,
            },
            shape: Some(s),
        };
        let mut nan = r.positions.clone();
        nan[7] = [f64::NAN, 0.0, 0.0];
        let s = input(&nan);
        assert_eq!(s.nonfinite_vertices, 1);
        let f = names(&gates_of(s));
        assert!(f.contains("finite"), "{f}");
        // Every vertex at one point.
        let one = vec![[1.0, 2.0, 3.0]; r.n_vertices()];
        let f = names(&gates_of(input(&one)));
        assert!(
            f.contains("min_scale") && f.contains("min_area_ratio"),
            "{f}"
        );
        // Flattened onto the line x = y.
        let line: Vec<_> = r.positions.iter().map(|p| [p[0], p[0], 0.0]).collect();
        let f = names(&gates_of(input(&line)));
        assert!(
            f.contains("min_area_ratio") && f.contains("max_flipped_share"),
            "{f}"
        );
        // Mirrored in x.
        let mirror: Vec<_> = r.positions.iter().map(|p| [-p[0], p[1], p[2]]).collect();
        let f = names(&gates_of(input(&mirror)));
        assert!(f.contains("handedness"), "{f}");
        // No vertex over the scan: nothing measured, and never "0 mm".
        let none = vec![None; r.n_vertices()];
        let s = shape_gates(&ShapeInput {
            reference: &r.positions,
            triangles: &r.triangles,
            registered: &r.positions,
            distance: &none,
            ray_hits: 0,
            icp_iterations: 5,
        });
        assert!(s.distance_mean_mm.is_nan() && s.coverage == 0.0, "{s:?}");
        let text = check(&gates_of(s), &GateParams::default()).join("\n");
        assert!(
            text.contains("unknown distance") && !text.contains("0.000 mm"),
            "{text}"
        );
        // With the gates off nothing is reported.
        let off = GateParams {
            enabled: false,
            ..GateParams::default()
        };
        assert!(check(&gates_of(input(&one)), &off).is_empty());
    }

    #[test]
    fn thresholds_are_validated_with_their_key() {
        let bad = GateParams {
            min_coverage: 1.5,
            ..GateParams::default()
        };
        assert!(matches!(bad.validate(), Err(crate::Error::Setting { .. })));
        let e = GateParams {
            min_coverage: 1.5,
            ..GateParams::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("gates.min_coverage"), "{e}");
        let e = GateParams {
            min_scale: 2.0,
            ..GateParams::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("gates.min_scale") && e.contains("max_scale"),
            "{e}"
        );
        let e = GateParams {
            max_distance_mean_mm: f64::NAN,
            ..GateParams::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("max_distance_mean_mm"), "{e}");
        GateParams::default().validate().unwrap();
    }
}
