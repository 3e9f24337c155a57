//! Registration: deforming the reference face onto a scan.
//!
//! [`register`] runs, in order: a thin-plate spline through the landmarks
//! the reference and the scan share ([`tps`](crate::geometry::tps), thesis 5.2 and eq. 4.1); an
//! optional coarse-to-fine refit of that spline on gated closest-point
//! matches ([`icp::refit_tps`]); with a shape model, its fit to the scan
//! ([`prior`]: the model as a prior on where every vertex belongs); then
//! the normal-ray ICP ([`icp`], thesis 5.2). The result has the reference's vertex count, order and triangles,
//! with every vertex moved onto the scan. Two presets are named:
//! [`RegisterParams::thesis`] (the thesis's settings) and
//! [`RegisterParams::default`] (chosen by measurement; see docs/registration.md).
//! [`Reference::new`] refuses a reference that cannot define a corpus (no
//! or too few triangles, coincident or non-finite vertices, landmarks off
//! its surface or on a line); [`gates`] measures every registration and
//! says whether it may be published.

pub mod gates;
pub mod icp;
pub mod prior;

use crate::anatomy::Landmarks;
use crate::error::{Error, Result};
use crate::geometry::spatial::SurfaceIndex;
use crate::geometry::tps::{PolyPart, Tps};
use crate::limits;
use crate::mesh::{self, Mesh};
use icp::{Fallback, IcpParams, RayCounts, RefitParams};
use prior::{ModelPrior, PriorFit, PriorParams};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Parameters of the landmark spline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TpsParams {
    /// Polynomial part: "affine" (thesis) or "similarity".
    pub poly: PolyPart,
    /// Regularisation weight (mm; 0 interpolates the landmarks exactly).
    pub lambda: f64,
}

/// All registration parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegisterParams {
    /// The landmark spline.
    pub tps: TpsParams,
    /// The coarse-to-fine refit (rounds = 0 disables it).
    pub refit: RefitParams,
    /// The normal-ray ICP.
    pub icp: IcpParams,
    /// The shape model's fit, when the reference has a model
    /// ([`Reference::with_prior`]; `build-corpus register --model-prior`).
    /// Left out of the serialised form while it has its defaults, so the
    /// build's cache keys, which hash these parameters, are those of the
    /// versions before it.
    #[serde(default, skip_serializing_if = "PriorParams::is_default")]
    pub prior: PriorParams,
}

impl RegisterParams {
    /// The bounds of `[register.refit]` and `[register.icp]` ([`crate::limits`]).
    pub fn check_bounds(&self) -> crate::Result<()> {
        limits::count(
            "register.refit.rounds",
            self.refit.rounds.into(),
            0,
            limits::REFIT_ROUNDS,
        )?;
        limits::count(
            "register.refit.samples",
            self.refit.samples as u64,
            if self.refit.rounds > 0 { 10 } else { 0 },
            limits::REFIT_SAMPLES,
        )?;
        limits::count(
            "register.icp.iterations",
            self.icp.iterations.into(),
            0,
            limits::ICP_ITERATIONS,
        )?;
        limits::count(
            "register.icp.smooth_passes",
            self.icp.smooth_passes.into(),
            0,
            limits::ICP_SMOOTH_PASSES,
        )
    }

    /// The thesis's settings (5.2): an affine TPS through the landmarks,
    /// then 5 ray iterations with alpha 0.2, no gates, closest-point
    /// fallback, no smoothing and no refit.
    pub fn thesis() -> Self {
        RegisterParams {
            tps: TpsParams {
                poly: PolyPart::Affine,
                lambda: 0.0,
            },
            refit: RefitParams {
                rounds: 0,
                ..Self::default().refit
            },
            icp: IcpParams {
                iterations: 5,
                alpha: 0.2,
                max_distance_mm: 1e9,
                max_normal_angle_deg: 180.0,
                exclude_border: false,
                fallback: Fallback::Nearest,
                smooth_passes: 0,
            },
            prior: PriorParams::default(),
        }
    }

    /// The preset named `name` ("thesis" or "default").
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "thesis" => Some(Self::thesis()),
            "default" => Some(Self::default()),
            _ => None,
        }
    }

    /// Checks ranges; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        let i = &self.icp;
        if !(i.alpha > 0.0 && i.alpha <= 1.0) {
            return Err(Error::setting(
                "register",
                format!("register.icp.alpha must be in (0, 1], not {}", i.alpha),
            ));
        }
        if !(i.max_distance_mm > 0.0) {
            return Err(Error::setting(
                "register",
                format!(
                    "register.icp.max_distance_mm must be > 0, not {}",
                    i.max_distance_mm
                ),
            ));
        }
        if !(0.0..=180.0).contains(&i.max_normal_angle_deg) {
            return Err(Error::setting(
                "register",
                format!(
                    "register.icp.max_normal_angle_deg must be in [0, 180], not {}",
                    i.max_normal_angle_deg
                ),
            ));
        }
        if !(self.tps.lambda >= 0.0 && self.tps.lambda.is_finite()) {
            return Err(Error::setting(
                "register",
                format!("register.tps.lambda must be >= 0, not {}", self.tps.lambda),
            ));
        }
        let r = &self.refit;
        if r.rounds > 0 {
            if r.samples < 10 {
                return Err(Error::setting(
                    "register",
                    format!("register.refit.samples must be >= 10, not {}", r.samples),
                ));
            }
            if !(r.lambda_start > 0.0 && r.lambda_end > 0.0) {
                return Err(Error::setting(
                    "register",
                    "register.refit.lambda_start and lambda_end must be > 0",
                ));
            }
            if !(r.landmark_weight > 0.0) {
                return Err(Error::setting(
                    "register",
                    "register.refit.landmark_weight must be > 0",
                ));
            }
            if !(r.max_distance_mm > 0.0) {
                return Err(Error::setting(
                    "register",
                    "register.refit.max_distance_mm must be > 0",
                ));
            }
        }
        self.prior.validate()
    }
}

impl Default for RegisterParams {
    fn default() -> Self {
        RegisterParams {
            tps: TpsParams {
                poly: PolyPart::Affine,
                lambda: 0.0,
            },
            refit: RefitParams {
                rounds: 50,
                poly: PolyPart::Affine,
                samples: 400,
                lambda_start: 300.0,
                lambda_end: 1.0,
                landmark_weight: 10.0,
                max_distance_mm: 10.0,
                max_normal_angle_deg: 60.0,
            },
            icp: IcpParams {
                iterations: 5,
                alpha: 0.5,
                max_distance_mm: 10.0,
                max_normal_angle_deg: 60.0,
                exclude_border: true,
                fallback: Fallback::Stay,
                smooth_passes: 3,
            },
            prior: PriorParams::default(),
        }
    }
}

/// The precomputed, face-independent data of a reference.
pub struct Reference {
    /// The reference mesh (canonical frame, mm).
    pub mesh: Mesh,
    /// Its landmarks.
    pub landmarks: Landmarks,
    /// Its 1-ring adjacency.
    pub adjacency: crate::mesh::Adjacency,
    /// Farthest-point samples for the refit.
    pub samples: Vec<u32>,
    /// The shape model that guides the registration, if any.
    pub prior: Option<ModelPrior>,
}

/// Fewest vertices a reference may have (its vertices are the corpus's).
pub const MIN_REFERENCE_VERTICES: usize = 100;

/// Fewest triangles a reference may have.
pub const MIN_REFERENCE_TRIANGLES: usize = 100;

/// Largest coordinate magnitude of a reference (mm; 1 km): beyond it the
/// spline's squared distances lose all precision (a reference scaled by
/// 1e300 registers to NaN).
pub const MAX_REFERENCE_COORDINATE_MM: f64 = 1e6;

/// Smallest extent (bounding-box diagonal, mm) of a reference: a face in
/// metres read as millimetres is a fifth of a millimetre across.
pub const MIN_REFERENCE_EXTENT_MM: f64 = 1.0;

/// Largest distance of a reference landmark from the reference surface, as
/// a share of the reference's bounding-box diagonal (about 15 mm on a
/// face; the landmarks of the shipped and sample references lie on it).
pub const MAX_REFERENCE_LANDMARK_OFFSET: f64 = 0.05;

/// Why `mesh` and `landmarks` cannot be a reference (the message says
/// what is wrong and what to do), or `Ok`.
pub fn check_reference(mesh: &Mesh, landmarks: &Landmarks) -> crate::Result<()> {
    fn bad(m: impl Into<String>) -> crate::Error {
        Error::input("reference", m)
    }
    mesh.validate("the reference mesh")
        .map_err(|e| bad(e.to_string()))?;
    let (nv, nt) = (mesh.n_vertices(), mesh.n_triangles());
    if nt == 0 {
        return Err(bad(format!(
            "the reference mesh has {nv} vertices and no triangles; the reference must be a triangle mesh (a point cloud cannot be registered)"
        )));
    }
    if nv < MIN_REFERENCE_VERTICES || nt < MIN_REFERENCE_TRIANGLES {
        return Err(bad(format!(
            "the reference mesh has {nv} vertices and {nt} triangles; a reference needs at least {MIN_REFERENCE_VERTICES} vertices and {MIN_REFERENCE_TRIANGLES} triangles (its topology is the corpus's)"
        )));
    }
    if let Some((i, p)) = mesh
        .positions
        .iter()
        .enumerate()
        .find(|(_, p)| p.iter().any(|c| c.abs() > MAX_REFERENCE_COORDINATE_MM))
    {
        return Err(bad(format!(
            "vertex {i} of the reference mesh lies at {p:?} mm, beyond {MAX_REFERENCE_COORDINATE_MM} mm (1 km) from the origin; check the reference's units (reference.units)"
        )));
    }
    let Some((lo, hi)) = mesh.bounds() else {
        return Err(bad("the reference mesh has no vertices"));
    };
    let extent = mesh::dist(lo, hi);
    if extent == 0.0 {
        return Err(bad(format!(
            "all {nv} vertices of the reference mesh are at one point {lo:?}; give a face mesh"
        )));
    }
    if extent < MIN_REFERENCE_EXTENT_MM {
        return Err(bad(format!(
            "the reference mesh spans only {extent:.4} mm; check its units (reference.units = \"m\" or \"cm\"?)"
        )));
    }
    let area: f64 = mesh
        .triangles
        .iter()
        .map(|t| 0.5 * mesh::norm(mesh::tri_cross(&mesh.positions, t)))
        .sum();
    if !(area > 1e-9 * extent * extent) {
        return Err(bad("every triangle of the reference mesh is degenerate (no area: its vertices lie on a line or coincide); give a face mesh",
        ));
    }
    if landmarks.len() < 3 {
        return Err(bad(format!(
            "the reference has {} landmarks; registration needs at least 3 (schemas/landmarks.md)",
            landmarks.len()
        )));
    }
    if let Some((n, p)) = landmarks
        .0
        .iter()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(bad(format!(
            "the reference landmark {} is not finite ({p:?})",
            n.as_str()
        )));
    }
    let pts: Vec<[f64; 3]> = landmarks.0.values().copied().collect();
    let spread = landmark_spread(&pts);
    match spread {
        Some((s1, s2)) if s1 > 0.0 && s2 > 1e-3 * s1 => {}
        _ => {
            return Err(bad(format!(
                "the reference's {} landmarks coincide or lie on a line; the spline needs them spread over the face",
                pts.len()
            )))
        }
    }
    let index = SurfaceIndex::new(mesh).map_err(|e| bad(format!("the reference mesh: {e}")))?;
    let limit = MAX_REFERENCE_LANDMARK_OFFSET * extent;
    for (n, p) in &landmarks.0 {
        let d = index.closest(*p).t;
        if !(d <= limit) {
            return Err(bad(format!(
                "the reference landmark {} lies {d:.1} mm from the reference surface (at most {limit:.1} mm, {} % of the mesh's {extent:.0} mm extent); the landmark file does not belong to this mesh, or is in other units or another frame",
                n.as_str(),
                100.0 * MAX_REFERENCE_LANDMARK_OFFSET
            )));
        }
    }
    Ok(())
}

/// The two largest standard deviations of `pts` about their mean, along
/// its principal axes (None when the eigensolver fails).
fn landmark_spread(pts: &[[f64; 3]]) -> Option<(f64, f64)> {
    let c = pts.iter().fold([0.0; 3], |a, p| {
        mesh::add(a, mesh::scale(*p, 1.0 / pts.len() as f64))
    });
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for p in pts {
        let d = mesh::sub(*p, c);
        for r in 0..3 {
            for k in 0..3 {
                m[(r, k)] += d[r] * d[k];
            }
        }
    }
    nalgebra::SymmetricEigen::try_new(m, f64::EPSILON, 1000).map(|e| {
        let mut v: Vec<f64> = e.eigenvalues.iter().map(|x| x.max(0.0).sqrt()).collect();
        v.sort_by(|a, b| b.total_cmp(a));
        (v[0], v[1])
    })
}

impl Reference {
    /// Prepares `mesh` and `landmarks` for registration with `samples`
    /// refit samples, after [`check_reference`] (whose message the error
    /// carries; the caller names the file).
    pub fn new(mesh: Mesh, landmarks: Landmarks, samples: usize) -> Result<Self> {
        check_reference(&mesh, &landmarks)
            .map_err(|e| Error::input("reference", e.into_message()))?;
        let adjacency = mesh.adjacency();
        let samples = icp::farthest_point_samples(&mesh.positions, samples);
        Ok(Reference {
            mesh,
            landmarks,
            adjacency,
            samples,
            prior: None,
        })
    }

    /// The reference with `prior` guiding every registration.
    pub fn with_prior(mut self, prior: ModelPrior) -> Self {
        self.prior = Some(prior);
        self
    }
}

/// The outcome of registering the reference onto one scan.
#[derive(Debug, Clone)]
pub struct Registration {
    /// Vertex positions after the landmark spline (iteration 0), then after
    /// the refit (if any) and after every ICP iteration; the last is the result.
    pub snapshots: Vec<Vec<[f64; 3]>>,
    /// Ray counts per ICP iteration.
    pub rays: Vec<RayCounts>,
    /// Accepted matches per refit round.
    pub refit_matches: Vec<u32>,
    /// The shape model's fit, when the reference has a model.
    pub prior: Option<PriorFit>,
    /// Wall time (ms): landmark spline, refit, model fit, ICP.
    pub ms: [f64; 4],
    /// The landmark names used.
    pub landmarks_used: Vec<crate::anatomy::LandmarkName>,
}

impl Registration {
    /// The registered positions.
    pub fn positions(&self) -> &[[f64; 3]] {
        self.snapshots.last().map(|v| &v[..]).unwrap_or(&[])
    }

    /// The step of each snapshot: (phase, ICP iteration from 1, or 0),
    /// with phases "tps", "refit", "prior" and "icp".
    pub fn phases(&self) -> Vec<(&'static str, u32)> {
        let mut out = vec![("tps", 0)];
        if !self.refit_matches.is_empty() {
            out.push(("refit", 0));
        }
        if self.prior.is_some() {
            out.push(("prior", 0));
        }
        out.extend((1..=self.rays.len() as u32).map(|i| ("icp", i)));
        out
    }
}

/// Registers `reference` onto the scan indexed by `scan` with landmarks
/// `scan_landmarks` (both in the canonical frame, mm).
pub fn register(
    reference: &Reference,
    scan: &SurfaceIndex,
    scan_landmarks: &Landmarks,
    p: &RegisterParams,
) -> Result<Registration> {
    let names = reference.landmarks.shared_names(scan_landmarks);
    let src: Vec<[f64; 3]> = names
        .iter()
        .filter_map(|n| reference.landmarks.get(*n))
        .collect();
    let dst: Vec<[f64; 3]> = names
        .iter()
        .filter_map(|n| scan_landmarks.get(*n))
        .collect();
    let need = if p.tps.poly == PolyPart::Affine { 4 } else { 3 };
    if names.len() < need {
        return Err(Error::input(
            "registration",
            format!(
                "the scan and the reference share {} landmark(s) ({}); the {:?} spline needs at least {need}",
                names.len(),
                names.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", "),
                p.tps.poly
            ),
        ));
    }
    let t0 = Instant::now();
    let tps = Tps::fit(&src, &dst, None, p.tps.lambda, p.tps.poly)?;
    let mut x = tps.apply_all(&reference.mesh.positions);
    let mut snapshots = vec![x.clone()];
    let ms_tps = t0.elapsed().as_secs_f64() * 1e3;

    let t1 = Instant::now();
    let mut refit_matches = Vec::new();
    if p.refit.rounds > 0 {
        let r = icp::refit_tps(
            &reference.mesh.positions,
            &reference.mesh.triangles,
            &reference.samples,
            &src,
            &dst,
            tps,
            scan,
            &p.refit,
        )?;
        x = r.tps.apply_all(&reference.mesh.positions);
        refit_matches = r.matches;
        snapshots.push(x.clone());
    }
    let ms_refit = t1.elapsed().as_secs_f64() * 1e3;

    let t_prior = Instant::now();
    let prior = match &reference.prior {
        Some(model) => {
            let f = prior::fit(
                model,
                &mut x,
                &reference.adjacency,
                scan,
                scan_landmarks,
                &names,
                &p.prior,
            )?;
            snapshots.push(x.clone());
            Some(f)
        }
        None => None,
    };
    let ms_prior = t_prior.elapsed().as_secs_f64() * 1e3;

    let t2 = Instant::now();
    let mut rays = Vec::new();
    for _ in 0..p.icp.iterations {
        rays.push(icp::icp_step(
            &mut x,
            &reference.mesh.triangles,
            &reference.adjacency,
            scan,
            &p.icp,
        ));
        snapshots.push(x.clone());
    }
    let ms_icp = t2.elapsed().as_secs_f64() * 1e3;
    Ok(Registration {
        snapshots,
        rays,
        refit_matches,
        prior,
        ms: [ms_tps, ms_refit, ms_prior, ms_icp],
        landmarks_used: names,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::LandmarkName;

    /// A bumpy open patch z = f(x, y) on a grid.
    fn patch(n: usize, f: impl Fn(f64, f64) -> f64) -> Mesh {
        let mut pos = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let x = -50.0 + 100.0 * i as f64 / (n - 1) as f64;
                let y = -50.0 + 100.0 * j as f64 / (n - 1) as f64;
                pos.push([x, y, f(x, y)]);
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

    fn bump(x: f64, y: f64) -> f64 {
        20.0 * (-(x * x + y * y) / 800.0).exp()
    }

    fn lms(m: &Mesh, n: usize) -> Landmarks {
        let mut l = Landmarks::new();
        let picks = [0, n - 1, n * (n - 1), n * n - 1, n * (n / 2) + n / 2, n / 3];
        for (k, &v) in picks.iter().enumerate() {
            l.insert(LandmarkName::ALL[k], m.positions[v]);
        }
        l
    }

    #[test]
    fn registering_a_scan_onto_itself_moves_nothing() {
        let m = patch(30, bump);
        let l = lms(&m, 30);
        for p in [RegisterParams::thesis(), RegisterParams::default()] {
            let reference = Reference::new(m.clone(), l.clone(), 100).unwrap();
            let idx = SurfaceIndex::new(&m).unwrap();
            let r = register(&reference, &idx, &l, &p).unwrap();
            let worst = r
                .positions()
                .iter()
                .zip(&m.positions)
                .map(|(a, b)| crate::mesh::dist(*a, *b))
                .fold(0.0, f64::max);
            assert!(worst < 1e-6, "worst displacement {worst}");
        }
    }

    #[test]
    fn icp_pulls_a_displaced_patch_onto_the_surface() {
        let scan = patch(60, bump);
        let reference_mesh = patch(25, |x, y| 0.6 * bump(x, y));
        let l_ref = lms(&reference_mesh, 25);
        // Landmarks on the scan at the same (x, y).
        let l_scan = l_ref.map(|p| [p[0], p[1], bump(p[0], p[1])]);
        let idx = SurfaceIndex::new(&scan).unwrap();
        let reference = Reference::new(reference_mesh, l_ref, 100).unwrap();
        let r = register(&reference, &idx, &l_scan, &RegisterParams::default()).unwrap();
        let d: f64 = r.positions().iter().map(|p| idx.closest(*p).t).sum::<f64>()
            / r.positions().len() as f64;
        assert!(d < 0.05, "mean distance to the surface {d} mm");
    }

    #[test]
    fn too_few_shared_landmarks_is_a_clear_error() {
        let m = patch(10, bump);
        let mut l = Landmarks::new();
        l.insert(LandmarkName::Pronasal, m.positions[0]);
        let reference = Reference::new(m.clone(), lms(&m, 10), 20).unwrap();
        let idx = SurfaceIndex::new(&m).unwrap();
        let e = register(&reference, &idx, &l, &RegisterParams::default()).unwrap_err();
        assert!(e.to_string().contains("share 1 landmark"), "{e}");
    }

    #[test]
    fn references_that_cannot_define_a_corpus_are_refused() {
        let m = patch(20, bump);
        let l = lms(&m, 20);
        assert!(Reference::new(m.clone(), l.clone(), 50).is_ok());
        let refused = |mesh: Mesh, lm: &Landmarks, needle: &str| {
            let e = Reference::new(mesh, lm.clone(), 50)
                .err()
                .unwrap_or_else(|| panic!("accepted; expected `{needle}`"))
                .to_string();
            assert!(e.contains(needle), "expected `{needle}` in: {e}");
        };
        // A point cloud: no triangles.
        refused(
            Mesh::new(m.positions.clone(), Vec::new()),
            &l,
            "no triangles",
        );
        // A single triangle.
        refused(
            Mesh::new(m.positions[..3].to_vec(), vec![[0, 1, 2]]),
            &l,
            "at least 100 vertices",
        );
        // Every vertex at one point.
        let one = Mesh::new(vec![[1.0, 2.0, 3.0]; m.n_vertices()], m.triangles.clone());
        refused(one, &l.map(|_| [1.0, 2.0, 3.0]), "at one point");
        // Every vertex on a line: all triangles degenerate.
        let line = Mesh::new(
            m.positions.iter().map(|p| [p[0], p[0], p[0]]).collect(),
            m.triangles.clone(),
        );
        refused(line, &l, "degenerate");
        // A face in metres read as millimetres.
        let tiny = Mesh::new(
            m.positions.iter().map(|p| mesh::scale(*p, 1e-3)).collect(),
            m.triangles.clone(),
        );
        refused(tiny, &l.map(|p| mesh::scale(p, 1e-3)), "spans only");
        // Scaled by 1e300 (the spline had given NaN vertices).
        let huge = Mesh::new(
            m.positions.iter().map(|p| mesh::scale(*p, 1e300)).collect(),
            m.triangles.clone(),
        );
        refused(huge, &l.map(|p| mesh::scale(p, 1e300)), "units");
        // Landmarks of another mesh, or on a line.
        refused(
            m.clone(),
            &l.map(|p| mesh::add(p, [0.0, 0.0, 500.0])),
            "from the reference surface",
        );
        let on_line = l.map(|p| [p[0], p[0], 0.0]);
        refused(m.clone(), &on_line, "on a line");
        refused(m.clone(), &l.map(|_| m.positions[0]), "coincide");
    }
}
