//! A virtual scanner for canonical-frame meshes: cylindrical, frontal
//! pinhole or orthographic.
//!
//! [`scan`] re-samples any mesh in the canonical frame (+z up, +y toward the
//! viewer) the way a cylindrical laser head scanner does (the thesis, 2.3,
//! describes such scans sampled at equally spaced angles and heights): a
//! grid of horizontal rays, one per (angle, height) cell, each starting outside the mesh's bounding cylinder and pointing at
//! the vertical axis through the mesh's centroid. With
//! [`Projection::Pinhole`] the rays instead leave one point in front of
//! the face (a frontal camera) through a regular image grid whose frame
//! cuts off the sides of the face; with [`Projection::Orthographic`] they
//! are parallel, along -y, on a regular (x, z) grid. A ray's first hit on a
//! surface that faces it (through [`SurfaceIndex::cast`]) becomes a scan
//! vertex; cells without a hit leave a hole. Neighbouring cells are
//! triangulated, two triangles per grid quad or one when a corner is
//! missing, and triangles with an edge much longer than the grid spacing
//! (depth discontinuities, such as the side of the nose against the cheek)
//! are skipped. The result is a new topology with known correspondence:
//! every scan vertex records the source triangle and barycentric
//! coordinates of its hit, so tests of registration can measure true
//! per-vertex errors, also on real meshes.
//!
//! Measurement errors are seeded and deterministic: Gaussian noise along
//! the ray, and *spikes*, a few vertices near given centres (the eyes, as
//! in the thesis's scans) thrown toward the viewer (+y) by several mm.
//! The `source` of a noisy or spiked vertex is still the true surface
//! point. *Holes* (given centres and radii) drop every hit whose true
//! surface point lies inside one, as a scanner loses the eyes or the inside
//! of the nostrils. Rays are cast in parallel; the output does not depend
//! on the thread count.

use crate::error::{Error, Result};
use crate::geometry::spatial::{SurfaceHit, SurfaceIndex};
use crate::mesh::{self, Mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use std::f64::consts::PI;

/// Settings of [`scan`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScanOptions {
    /// About how many vertices the scan should have (the grid resolution
    /// is chosen for it; the result is within a few per cent).
    pub target_vertices: usize,
    /// Range of ray angles around the axis, in degrees: 0 looks from the
    /// front (+y) and positive angles come from +x (the subject's right).
    pub theta_range_deg: (f64, f64),
    /// The scanner's vertical axis (x, y); `None` uses the mesh's vertex
    /// centroid.
    pub axis: Option<[f64; 2]>,
    /// Seed of the noise and spikes (ChaCha8).
    pub seed: u64,
    /// Standard deviation (mm) of the Gaussian noise along each ray.
    pub noise_sigma: f64,
    /// Centres around which spikes are thrown.
    pub spike_centres: Vec<[f64; 3]>,
    /// Spikes per centre (fewer when fewer scan vertices lie close enough).
    pub spikes_per_centre: usize,
    /// Scan vertices within this distance (mm) of a centre may be spiked.
    pub spike_radius: f64,
    /// Range (mm) of a spike's displacement toward +y.
    pub spike_height: (f64, f64),
    /// A triangle is skipped when an edge is longer than this many grid
    /// spacings.
    pub max_edge_factor: f64,
    /// Ignore hits on triangles that face away from the ray (the inside of
    /// an open shell), as a scanner cannot see them.
    pub cull_back_faces: bool,
    /// How the rays are laid out (default cylindrical; `theta_range_deg`
    /// and `axis` apply to the cylindrical scanner only).
    pub projection: Projection,
    /// Holes: (centre, radius in mm); a hit whose true surface point lies
    /// within a radius of its centre is dropped.
    pub holes: Vec<([f64; 3], f64)>,
}

/// The layout of a scanner's rays.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Projection {
    /// Horizontal rays toward a vertical axis, at equally spaced angles
    /// and heights (a cylindrical laser head scanner).
    #[default]
    Cylindrical,
    /// A pinhole camera on the +y side, `distance_mm` in front of the
    /// mesh's foremost point, level with the centre of its bounding box,
    /// looking along -y. The rays pass through a regular image grid; the
    /// frame spans, at the depth of the mesh's deepest point, the central
    /// `width_fraction` of its width (so at most that share at any depth:
    /// the sides of a face are cut off) and its height.
    Pinhole {
        /// From the camera to the mesh's foremost point (mm).
        distance_mm: f64,
        /// Share of the mesh's width inside the frame (0 to 1].
        width_fraction: f64,
    },
    /// Parallel rays along -y on a regular (x, z) grid over the mesh's
    /// height and the central `width_fraction` of its width.
    Orthographic {
        /// Share of the mesh's width inside the grid (0 to 1].
        width_fraction: f64,
    },
}

impl Default for ScanOptions {
    fn default() -> Self {
        ScanOptions {
            target_vertices: 65_000,
            theta_range_deg: (-125.0, 125.0),
            axis: None,
            seed: 0,
            noise_sigma: 0.1,
            spike_centres: Vec::new(),
            spikes_per_centre: 0,
            spike_radius: 7.0,
            spike_height: (3.0, 8.0),
            max_edge_factor: 4.0,
            cull_back_faces: true,
            projection: Projection::Cylindrical,
            holes: Vec::new(),
        }
    }
}

/// The geometry of a scan's ray grid. For the cylindrical scanner the
/// columns are angles and the rows heights; for the planar ones (pinhole,
/// orthographic) the columns run toward +x and the rows toward +z over the
/// image, whose coordinates are in mm (orthographic) or the tangents of the
/// ray angles, x and z over depth (pinhole).
#[derive(Debug, Clone, PartialEq)]
pub struct ScanGrid {
    /// Number of ray heights (grid rows, bottom to top).
    pub rows: usize,
    /// Number of ray angles (grid columns, in increasing angle or x).
    pub cols: usize,
    /// The scanner axis (x, y); for the planar scanners the camera's (x, y)
    /// (orthographic: the x of the grid's centre and the y where rays start).
    pub axis: [f64; 2],
    /// Lowest and highest ray height (mm; pinhole: image z coordinate).
    pub z_range: (f64, f64),
    /// First and last ray angle (radians; planar: image x coordinate).
    pub theta_range: (f64, f64),
    /// Per scan vertex, its grid cell `row * cols + col`.
    pub cells: Vec<u32>,
}

/// A virtual scan.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// The scanned mesh: vertices in row-major grid order.
    pub mesh: Mesh,
    /// Per scan vertex, the source triangle and the barycentric
    /// coordinates of the true surface point it measures.
    pub source: Vec<(u32, [f64; 3])>,
    /// The ray grid.
    pub grid: ScanGrid,
}

impl Scan {
    /// The source points of the scan vertices evaluated on `mesh`, which
    /// must have the topology of the scanned mesh (the scanned mesh itself
    /// gives the noise-free scan; another face in the same topology, such
    /// as another SIMPOP face, gives the corresponding points on it).
    pub fn source_points(&self, mesh: &Mesh) -> Result<Vec<[f64; 3]>> {
        let n = mesh.positions.len();
        self.source
            .iter()
            .map(|&(tri, b)| {
                let t = mesh
                    .triangles
                    .get(tri as usize)
                    .filter(|t| t.iter().all(|&v| (v as usize) < n))
                    .ok_or_else(|| {
                        Error::input(
                            "scan source",
                            format!(
                                "triangle {tri} is not in the given mesh ({} triangles, {n} vertices): \
                                 it must share the scanned mesh's topology",
                                mesh.triangles.len()
                            ),
                        )
                    })?;
                let mut q = [0.0; 3];
                for k in 0..3 {
                    q = mesh::add(q, mesh::scale(mesh.positions[t[k] as usize], b[k]));
                }
                Ok(q)
            })
            .collect()
    }
}

/// The most rays a scan may cast (a guard against degenerate meshes, such
/// as one lying almost on the axis, that would need an absurd grid).
const MAX_RAYS: usize = 60_000_000;

/// The rig: where rays start and how they are laid out.
#[derive(Clone, Copy)]
struct Rig {
    axis: [f64; 2],
    radius: f64,
    z: (f64, f64),
    theta: (f64, f64),
    wraps: bool,
}

impl Rig {
    fn dz(&self, rows: usize) -> f64 {
        (self.z.1 - self.z.0) / rows as f64
    }

    fn dtheta(&self, cols: usize) -> f64 {
        (self.theta.1 - self.theta.0) / cols as f64
    }

    /// Height and angle of cell (i, j), at the cell centre.
    fn cell(&self, rows: usize, cols: usize, i: usize, j: usize) -> (f64, f64) {
        (
            self.z.0 + (i as f64 + 0.5) * self.dz(rows),
            self.theta.0 + (j as f64 + 0.5) * self.dtheta(cols),
        )
    }

    fn ray(&self, z: f64, theta: f64) -> ([f64; 3], [f64; 3]) {
        let (sn, cs) = theta.sin_cos();
        let origin = [
            self.axis[0] + self.radius * sn,
            self.axis[1] + self.radius * cs,
            z,
        ];
        (origin, [-sn, -cs, 0.0])
    }
}

fn hit_faces_ray(mesh: &Mesh, hit: &SurfaceHit, dir: [f64; 3]) -> bool {
    let c = mesh::tri_cross(&mesh.positions, &mesh.triangles[hit.triangle as usize]);
    mesh::dot(c, dir) < 0.0
}

/// A planar rig: a pinhole camera (`centre`) or parallel rays along -y
/// starting on the plane `y = y0` (orthographic), through a regular image
/// grid over `u` (toward +x) and `v` (toward +z). Image coordinates are mm
/// (orthographic) or x and z over the depth below the camera (pinhole).
#[derive(Clone, Copy)]
struct Planar {
    centre: Option<[f64; 3]>,
    x0: f64,
    y0: f64,
    u: (f64, f64),
    v: (f64, f64),
    max_t: f64,
}

impl Planar {
    fn du(&self, cols: usize) -> f64 {
        (self.u.1 - self.u.0) / cols as f64
    }

    fn dv(&self, rows: usize) -> f64 {
        (self.v.1 - self.v.0) / rows as f64
    }

    /// Image coordinates (v, u) of cell (i, j), at the cell centre.
    fn cell(&self, rows: usize, cols: usize, i: usize, j: usize) -> (f64, f64) {
        (
            self.v.0 + (i as f64 + 0.5) * self.dv(rows),
            self.u.0 + (j as f64 + 0.5) * self.du(cols),
        )
    }

    fn ray(&self, v: f64, u: f64) -> ([f64; 3], [f64; 3]) {
        match self.centre {
            Some(c) => {
                let d = [u, -1.0, v];
                (c, mesh::scale(d, 1.0 / mesh::norm(d)))
            }
            None => ([u, self.y0, v], [0.0, -1.0, 0.0]),
        }
    }

    /// The spacing of neighbouring rays at `p` (mm).
    fn spacing(&self, rows: usize, cols: usize, p: [f64; 3]) -> f64 {
        let d = self.du(cols).max(self.dv(rows));
        match self.centre {
            Some(c) => d * (c[1] - p[1]).max(0.0),
            None => d,
        }
    }
}

/// How a scan's rays are laid out.
enum Layout {
    Cylinder(Rig),
    Planar(Planar),
}

impl Layout {
    /// The ray of cell (i, j): origin and unit direction.
    fn ray_at(&self, rows: usize, cols: usize, i: usize, j: usize) -> ([f64; 3], [f64; 3]) {
        match self {
            Layout::Cylinder(rig) => {
                let (z, th) = rig.cell(rows, cols, i, j);
                rig.ray(z, th)
            }
            Layout::Planar(p) => {
                let (v, u) = p.cell(rows, cols, i, j);
                p.ray(v, u)
            }
        }
    }

    fn max_t(&self) -> f64 {
        match self {
            Layout::Cylinder(rig) => 2.0 * rig.radius,
            Layout::Planar(p) => p.max_t,
        }
    }

    /// The grid coordinates of cell (i, j): (height, angle) or (v, u).
    fn cell(&self, rows: usize, cols: usize, i: usize, j: usize) -> (f64, f64) {
        match self {
            Layout::Cylinder(rig) => rig.cell(rows, cols, i, j),
            Layout::Planar(p) => p.cell(rows, cols, i, j),
        }
    }

    fn axis(&self) -> [f64; 2] {
        match self {
            Layout::Cylinder(rig) => rig.axis,
            Layout::Planar(p) => [p.x0, p.centre.map_or(p.y0, |c| c[1])],
        }
    }

    fn wraps(&self) -> bool {
        match self {
            Layout::Cylinder(rig) => rig.wraps,
            Layout::Planar(_) => false,
        }
    }

    /// The longest edge a triangle over the hits `present` may have:
    /// `factor` ray spacings at the farthest of them.
    fn edge_limit(
        &self,
        rows: usize,
        cols: usize,
        present: &[u32],
        p: &[[f64; 3]],
        factor: f64,
    ) -> f64 {
        match self {
            Layout::Cylinder(rig) => {
                let dz = rig.dz(rows);
                let dth = rig.dtheta(cols).abs();
                let reach = present
                    .iter()
                    .map(|&v| horizontal_distance(p[v as usize], rig.axis))
                    .fold(0.0, f64::max);
                factor * dz.max(dth * reach)
            }
            Layout::Planar(pl) => {
                factor
                    * present
                        .iter()
                        .map(|&v| pl.spacing(rows, cols, p[v as usize]))
                        .fold(0.0, f64::max)
            }
        }
    }
}

/// Casts the whole grid, row-major; in parallel over rows, deterministic.
fn cast_grid(
    mesh: &Mesh,
    index: &SurfaceIndex,
    rig: &Layout,
    rows: usize,
    cols: usize,
    cull: bool,
) -> Vec<Option<SurfaceHit>> {
    let max_t = rig.max_t();
    let per_row: Vec<Vec<Option<SurfaceHit>>> = (0..rows)
        .into_par_iter()
        .map(|i| {
            (0..cols)
                .map(|j| {
                    let (o, d) = rig.ray_at(rows, cols, i, j);
                    index
                        .cast(o, d, max_t)
                        .filter(|h| !cull || hit_faces_ray(mesh, h, d))
                })
                .collect()
        })
        .collect();
    per_row.into_iter().flatten().collect()
}

fn horizontal_distance(p: [f64; 3], axis: [f64; 2]) -> f64 {
    (p[0] - axis[0]).hypot(p[1] - axis[1])
}

/// Grid rows and columns for `target` hits, given a pilot scan's hit
/// fraction and the mean distance of its hits from the axis (cells about
/// square at that distance).
fn resolution(rig: &Rig, target: usize, fraction: f64, mean_radius: f64) -> (usize, usize) {
    let height = rig.z.1 - rig.z.0;
    let span = rig.theta.1 - rig.theta.0;
    let dtheta = (height * span * fraction / (mean_radius * target as f64)).sqrt();
    let cols = ((span / dtheta).round() as usize).max(2);
    let rows = ((height / (mean_radius * dtheta)).round() as usize).max(2);
    (rows, cols)
}

/// Planar grid rows and columns for `target` hits, given a pilot scan's
/// hit fraction (cells square in image coordinates).
fn planar_resolution(p: &Planar, target: usize, fraction: f64) -> (usize, usize) {
    let (w, h) = (p.u.1 - p.u.0, p.v.1 - p.v.0);
    let d = (w * h * fraction / target as f64).sqrt();
    let cols = ((w / d).round() as usize).max(2);
    let rows = ((h / d).round() as usize).max(2);
    (rows, cols)
}

fn check_rays(rows: usize, cols: usize) -> Result<()> {
    if rows.saturating_mul(cols) > MAX_RAYS {
        return Err(Error::input(
            "scanned mesh",
            format!(
                "the target needs a {rows} x {cols} ray grid: the mesh is too thin around \
                 the scanner axis (set `axis`) or the target is too large"
            ),
        ));
    }
    Ok(())
}

fn check_options(opts: &ScanOptions) -> Result<()> {
    let bad = |m: String| Err(Error::setting("scanner options", m));
    if opts.target_vertices == 0 || opts.target_vertices > 20_000_000 {
        return bad(format!(
            "target_vertices must be between 1 and 20,000,000, not {}",
            opts.target_vertices
        ));
    }
    let (a, b) = opts.theta_range_deg;
    if !(a.is_finite() && b.is_finite() && b > a && b - a <= 360.0) {
        return bad(format!(
            "theta_range_deg must be an increasing range of at most 360 degrees, not {a}..{b}"
        ));
    }
    if !(opts.noise_sigma.is_finite() && opts.noise_sigma >= 0.0) {
        return bad(format!(
            "noise_sigma must be >= 0 mm, not {}",
            opts.noise_sigma
        ));
    }
    let (lo, hi) = opts.spike_height;
    if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi) {
        return bad(format!(
            "spike_height must be a range 0 <= lo <= hi, not {lo}..{hi}"
        ));
    }
    if !(opts.spike_radius.is_finite() && opts.spike_radius > 0.0) {
        return bad(format!(
            "spike_radius must be > 0 mm, not {}",
            opts.spike_radius
        ));
    }
    if !(opts.max_edge_factor.is_finite() && opts.max_edge_factor > 0.0) {
        return bad(format!(
            "max_edge_factor must be > 0, not {}",
            opts.max_edge_factor
        ));
    }
    if let Some(ax) = opts.axis {
        if !ax.iter().all(|c| c.is_finite()) {
            return bad(format!("axis must be finite, not {ax:?}"));
        }
    }
    if opts.spike_centres.iter().flatten().any(|c| !c.is_finite()) {
        return bad("spike centres must be finite".into());
    }
    if opts
        .holes
        .iter()
        .any(|(c, r)| c.iter().any(|x| !x.is_finite()) || !(r.is_finite() && *r > 0.0))
    {
        return bad("holes need finite centres and radii > 0 mm".into());
    }
    let fraction = match opts.projection {
        Projection::Cylindrical => 1.0,
        Projection::Pinhole {
            distance_mm,
            width_fraction,
        } => {
            if !(distance_mm.is_finite() && distance_mm > 0.0) {
                return bad(format!(
                    "the pinhole camera's distance must be > 0 mm, not {distance_mm}"
                ));
            }
            width_fraction
        }
        Projection::Orthographic { width_fraction } => width_fraction,
    };
    if !(fraction > 0.0 && fraction <= 1.0) {
        return bad(format!("width_fraction must be in (0, 1], not {fraction}"));
    }
    Ok(())
}

/// Scans `mesh` (canonical frame) with a cylindrical grid of horizontal
/// rays. Fails on invalid options, on a mesh without triangles or vertical
/// extent, or when no ray hits it.
pub fn scan(mesh: &Mesh, opts: &ScanOptions) -> Result<Scan> {
    check_options(opts)?;
    mesh.validate("scanned mesh")?;
    let (lo, hi) = mesh
        .bounds()
        .ok_or_else(|| Error::input("scanned mesh", "the mesh has no vertices"))?;
    if hi[2] - lo[2] <= 0.0 {
        return Err(Error::input(
            "scanned mesh",
            "the mesh has no vertical extent",
        ));
    }
    let index = SurfaceIndex::new(mesh)?;
    let (rig, rows, cols, hits) = match opts.projection {
        Projection::Cylindrical => cylinder_grid(mesh, &index, lo, hi, opts)?,
        Projection::Pinhole { .. } | Projection::Orthographic { .. } => {
            planar_grid(mesh, &index, lo, hi, opts)?
        }
    };
    Ok(assemble(mesh, &rig, rows, cols, &hits, opts))
}

/// The grid of hits and its size, from a pilot scan and the target count.
type Grid = (Layout, usize, usize, Vec<Option<SurfaceHit>>);

/// Casts the full grid once for the `first` size and, if its count is off
/// the target by more than 5 %, once more at a size corrected for it.
fn cast_to_target(
    mesh: &Mesh,
    index: &SurfaceIndex,
    rig: Layout,
    first: (usize, usize),
    opts: &ScanOptions,
) -> Result<Grid> {
    let (mut rows, mut cols) = first;
    check_rays(rows, cols)?;
    let mut hits = cast_grid(mesh, index, &rig, rows, cols, opts.cull_back_faces);
    let count = hits.iter().flatten().count();
    let ratio = count as f64 / opts.target_vertices as f64;
    if count > 0 && (ratio - 1.0).abs() > 0.05 {
        let f = ratio.sqrt();
        rows = ((rows as f64 / f).round() as usize).max(2);
        cols = ((cols as f64 / f).round() as usize).max(2);
        check_rays(rows, cols)?;
        hits = cast_grid(mesh, index, &rig, rows, cols, opts.cull_back_faces);
    }
    Ok((rig, rows, cols, hits))
}

const NO_HIT: &str =
    "no scanner ray hits the mesh: is it in the canonical frame (+z up, +y front)?";

fn cylinder_grid(
    mesh: &Mesh,
    index: &SurfaceIndex,
    lo: [f64; 3],
    hi: [f64; 3],
    opts: &ScanOptions,
) -> Result<Grid> {
    let axis = opts.axis.unwrap_or_else(|| {
        let n = mesh.positions.len() as f64;
        let (sx, sy) = mesh
            .positions
            .iter()
            .fold((0.0, 0.0), |(x, y), p| (x + p[0], y + p[1]));
        [sx / n, sy / n]
    });
    let reach = mesh
        .positions
        .iter()
        .map(|&p| horizontal_distance(p, axis))
        .fold(0.0, f64::max);
    let (t0, t1) = opts.theta_range_deg;
    let rig = Rig {
        axis,
        radius: reach * 1.01 + 1.0,
        z: (lo[2], hi[2]),
        theta: (t0 * PI / 180.0, t1 * PI / 180.0),
        wraps: t1 - t0 >= 360.0 - 1e-9,
    };

    // A pilot scan estimates the hit fraction and the distance of the
    // surface from the axis; the full grid follows, refined once if its
    // count is off.
    let pilot = 64;
    let hits = cast_grid(
        mesh,
        index,
        &Layout::Cylinder(rig),
        pilot,
        pilot,
        opts.cull_back_faces,
    );
    let (n, sum_r) = hits.iter().flatten().fold((0usize, 0.0), |(n, r), h| {
        (n + 1, r + horizontal_distance(h.point, axis))
    });
    if n == 0 {
        return Err(Error::input("scanned mesh", NO_HIT));
    }
    let fraction = n as f64 / (pilot * pilot) as f64;
    let mean_radius = (sum_r / n as f64).max(1e-6);
    let first = resolution(&rig, opts.target_vertices, fraction, mean_radius);
    cast_to_target(mesh, index, Layout::Cylinder(rig), first, opts)
}

fn planar_grid(
    mesh: &Mesh,
    index: &SurfaceIndex,
    lo: [f64; 3],
    hi: [f64; 3],
    opts: &ScanOptions,
) -> Result<Grid> {
    let cx = 0.5 * (lo[0] + hi[0]);
    let cz = 0.5 * (lo[2] + hi[2]);
    let depth = hi[1] - lo[1];
    // Pinhole: image coordinates per mm across at the deepest point's depth
    // (the frame's width, so that it holds at most that share at any
    // depth) and at the foremost point's (its height, so that the whole
    // height is in the frame at every depth).
    let (centre, scale, fraction) = match opts.projection {
        Projection::Pinhole {
            distance_mm,
            width_fraction,
        } => (
            Some([cx, hi[1] + distance_mm, cz]),
            (1.0 / (distance_mm + depth), 1.0 / distance_mm),
            width_fraction,
        ),
        Projection::Orthographic { width_fraction } => (None, (1.0, 1.0), width_fraction),
        Projection::Cylindrical => unreachable!("planar_grid is called for planar projections"),
    };
    let half_w = 0.5 * fraction * (hi[0] - lo[0]);
    let (u, v) = match centre {
        Some(_) => (
            (-half_w * scale.0, half_w * scale.0),
            ((lo[2] - cz) * scale.1, (hi[2] - cz) * scale.1),
        ),
        None => ((cx - half_w, cx + half_w), (lo[2], hi[2])),
    };
    let reach = match centre {
        // Far enough to pass the deepest point from any ray of the frame.
        Some(c) => {
            let far = c[1] - lo[1];
            let spread = u.0.abs().max(u.1.abs()).hypot(v.0.abs().max(v.1.abs()));
            far * (1.0 + spread * spread).sqrt() + 1.0
        }
        None => depth + 2.0,
    };
    let y0 = hi[1] + 1.0;
    let planar = Planar {
        centre,
        x0: cx,
        y0,
        u,
        v,
        max_t: reach,
    };
    let pilot = 64;
    let hits = cast_grid(
        mesh,
        index,
        &Layout::Planar(planar),
        pilot,
        pilot,
        opts.cull_back_faces,
    );
    let n = hits.iter().flatten().count();
    if n == 0 {
        return Err(Error::input("scanned mesh", NO_HIT));
    }
    let first = planar_resolution(
        &planar,
        opts.target_vertices,
        n as f64 / (pilot * pilot) as f64,
    );
    cast_to_target(mesh, index, Layout::Planar(planar), first, opts)
}

/// Builds the scan from the hit grid: noise, triangulation, spikes, colours.
fn assemble(
    mesh: &Mesh,
    rig: &Layout,
    rows: usize,
    cols: usize,
    hits: &[Option<SurfaceHit>],
    opts: &ScanOptions,
) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut vertex_of = vec![u32::MAX; rows * cols];
    let mut positions = Vec::new();
    let mut source = Vec::new();
    let mut cells = Vec::new();
    for (c, h) in hits.iter().enumerate() {
        let Some(h) = h else { continue };
        let (i, j) = (c / cols, c % cols);
        let (o, d) = rig.ray_at(rows, cols, i, j);
        let noise: f64 = if opts.noise_sigma > 0.0 {
            opts.noise_sigma * rng.sample::<f64, _>(StandardNormal)
        } else {
            0.0
        };
        if opts
            .holes
            .iter()
            .any(|(centre, r)| mesh::dist(h.point, *centre) <= *r)
        {
            continue;
        }
        vertex_of[c] = positions.len() as u32;
        positions.push(mesh::add(o, mesh::scale(d, h.t + noise)));
        source.push((h.triangle, h.bary));
        cells.push(c as u32);
    }

    let triangles = triangulate(
        rig,
        rows,
        cols,
        &vertex_of,
        &positions,
        opts.max_edge_factor,
    );

    // Spikes, after triangulation so that they stay connected.
    let r2 = opts.spike_radius * opts.spike_radius;
    let (h0, h1) = opts.spike_height;
    for centre in &opts.spike_centres {
        let mut near: Vec<usize> = (0..positions.len())
            .filter(|&v| {
                let d = mesh::sub(positions[v], *centre);
                mesh::dot(d, d) <= r2
            })
            .collect();
        let k = opts.spikes_per_centre.min(near.len());
        for m in 0..k {
            let pick = rng.random_range(m..near.len());
            near.swap(m, pick);
            let lift = if h1 > h0 {
                rng.random_range(h0..=h1)
            } else {
                h0
            };
            positions[near[m]][1] += lift;
        }
    }

    let colors = mesh.colors.as_ref().map(|cs| {
        source
            .iter()
            .map(|&(tri, b)| {
                let t = mesh.triangles[tri as usize];
                let mut c = [0.0f32; 3];
                for k in 0..3 {
                    let ck = cs[t[k] as usize];
                    for (ch, v) in c.iter_mut().zip(ck) {
                        *ch += b[k] as f32 * v;
                    }
                }
                c.map(|v| v.clamp(0.0, 1.0))
            })
            .collect()
    });
    Scan {
        mesh: Mesh {
            positions,
            triangles,
            colors,
        },
        source,
        grid: ScanGrid {
            rows,
            cols,
            axis: rig.axis(),
            z_range: (
                rig.cell(rows, cols, 0, 0).0,
                rig.cell(rows, cols, rows - 1, 0).0,
            ),
            theta_range: (
                rig.cell(rows, cols, 0, 0).1,
                rig.cell(rows, cols, 0, cols - 1).1,
            ),
            cells,
        },
    }
}

/// Triangulates neighbouring hit cells. Each quad's corners are taken in
/// the order (i, j), (i+1, j), (i+1, j+1), (i, j+1): up, then toward larger
/// angle (or x), which is counter-clockwise seen from outside the cylinder
/// (or from the camera).
fn triangulate(
    rig: &Layout,
    rows: usize,
    cols: usize,
    vertex_of: &[u32],
    p: &[[f64; 3]],
    factor: f64,
) -> Vec<[u32; 3]> {
    let quad_cols = if rig.wraps() { cols } else { cols - 1 };
    let mut tris = Vec::new();
    for i in 0..rows - 1 {
        for j in 0..quad_cols {
            let j1 = (j + 1) % cols;
            let corner = [
                vertex_of[i * cols + j],
                vertex_of[(i + 1) * cols + j],
                vertex_of[(i + 1) * cols + j1],
                vertex_of[i * cols + j1],
            ];
            let present: Vec<u32> = corner.iter().copied().filter(|&v| v != u32::MAX).collect();
            if present.len() < 3 {
                continue;
            }
            let limit = rig.edge_limit(rows, cols, &present, p, factor);
            let ok = |t: [u32; 3]| {
                (0..3).all(|k| mesh::dist(p[t[k] as usize], p[t[(k + 1) % 3] as usize]) <= limit)
            };
            if present.len() == 3 {
                let t = [present[0], present[1], present[2]];
                if ok(t) {
                    tris.push(t);
                }
                continue;
            }
            let [a, b, c, d] = corner;
            let split_ac = [[a, b, c], [a, c, d]];
            let split_bd = [[a, b, d], [b, c, d]];
            let n_ac = split_ac.iter().filter(|&&t| ok(t)).count();
            let n_bd = split_bd.iter().filter(|&&t| ok(t)).count();
            let ac = mesh::dist(p[a as usize], p[c as usize]);
            let bd = mesh::dist(p[b as usize], p[d as usize]);
            let split = if n_ac > n_bd || (n_ac == n_bd && ac <= bd) {
                split_ac
            } else {
                split_bd
            };
            tris.extend(split.into_iter().filter(|&t| ok(t)));
        }
    }
    tris
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{dist, dot, norm, sub};

    /// A UV sphere of radius `r` about `c`, triangles outward.
    fn sphere(c: [f64; 3], r: f64, n_lat: usize, n_lon: usize) -> Mesh {
        let mut p = vec![[c[0], c[1], c[2] - r]];
        for i in 1..n_lat {
            let phi = PI * i as f64 / n_lat as f64 - PI / 2.0;
            for j in 0..n_lon {
                let th = 2.0 * PI * j as f64 / n_lon as f64;
                p.push([
                    c[0] + r * phi.cos() * th.cos(),
                    c[1] + r * phi.cos() * th.sin(),
                    c[2] + r * phi.sin(),
                ]);
            }
        }
        p.push([c[0], c[1], c[2] + r]);
        let top = (p.len() - 1) as u32;
        let ring = |i: usize, j: usize| (1 + (i - 1) * n_lon + j % n_lon) as u32;
        let mut t = Vec::new();
        for j in 0..n_lon {
            t.push([0, ring(1, j + 1), ring(1, j)]);
            t.push([top, ring(n_lat - 1, j), ring(n_lat - 1, j + 1)]);
        }
        for i in 1..n_lat - 1 {
            for j in 0..n_lon {
                t.push([ring(i, j), ring(i, j + 1), ring(i + 1, j + 1)]);
                t.push([ring(i, j), ring(i + 1, j + 1), ring(i + 1, j)]);
            }
        }
        Mesh::new(p, t)
    }

    /// An open cylinder of radius `r` about the z axis through (cx, cy),
    /// triangles outward, with colours varying with height.
    fn cylinder(cx: f64, cy: f64, r: f64, h: f64, n_z: usize, n_th: usize) -> Mesh {
        let mut p = Vec::new();
        let mut col = Vec::new();
        for i in 0..n_z {
            let z = h * i as f64 / (n_z - 1) as f64;
            for j in 0..n_th {
                let th = 2.0 * PI * j as f64 / n_th as f64;
                p.push([cx + r * th.cos(), cy + r * th.sin(), z]);
                col.push([(z / h) as f32, 0.5, 1.0 - (z / h) as f32]);
            }
        }
        let mut t = Vec::new();
        for i in 0..n_z - 1 {
            for j in 0..n_th {
                let a = (i * n_th + j) as u32;
                let b = (i * n_th + (j + 1) % n_th) as u32;
                let c = ((i + 1) * n_th + (j + 1) % n_th) as u32;
                let d = ((i + 1) * n_th + j) as u32;
                t.push([a, b, c]);
                t.push([a, c, d]);
            }
        }
        Mesh {
            positions: p,
            triangles: t,
            colors: Some(col),
        }
    }

    fn source_point(m: &Mesh, (tri, b): (u32, [f64; 3])) -> [f64; 3] {
        let t = m.triangles[tri as usize];
        let mut q = [0.0; 3];
        for k in 0..3 {
            q = mesh::add(q, mesh::scale(m.positions[t[k] as usize], b[k]));
        }
        q
    }

    #[test]
    fn sphere_scan_lies_on_the_sphere_and_sources_reproduce_it() {
        let c = [5.0, -3.0, 120.0];
        let m = sphere(c, 60.0, 120, 240);
        // Its facets (about 1.6 mm) are within 0.011 mm of the sphere.
        let exact = scan(
            &m,
            &ScanOptions {
                target_vertices: 8000,
                noise_sigma: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(!exact.mesh.triangles.is_empty());
        for (p, s) in exact.mesh.positions.iter().zip(&exact.source) {
            assert!((dist(*p, c) - 60.0).abs() < 0.012);
            assert!(dist(source_point(&m, *s), *p) < 1e-9);
            assert!((s.1.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
        let sigma = 0.2;
        let noisy = scan(
            &m,
            &ScanOptions {
                target_vertices: 8000,
                noise_sigma: sigma,
                seed: 3,
                ..Default::default()
            },
        )
        .unwrap();
        let dev: Vec<f64> = noisy
            .mesh
            .positions
            .iter()
            .zip(&noisy.source)
            .map(|(p, s)| dist(*p, source_point(&m, *s)))
            .collect();
        let rms = (dev.iter().map(|d| d * d).sum::<f64>() / dev.len() as f64).sqrt();
        assert!((rms / sigma - 1.0).abs() < 0.1, "rms {rms}");
        assert!(dev.iter().all(|&d| d < 6.0 * sigma));
        for (p, _) in noisy.mesh.positions.iter().zip(&noisy.source) {
            assert!((dist(*p, c) - 60.0).abs() < 6.0 * sigma + 0.012);
        }
    }

    #[test]
    fn cylinder_scan_hits_the_target_count_and_is_outward() {
        let m = cylinder(10.0, 20.0, 50.0, 100.0, 60, 180);
        for target in [3_000, 20_000] {
            let s = scan(
                &m,
                &ScanOptions {
                    target_vertices: target,
                    theta_range_deg: (-180.0, 180.0),
                    ..Default::default()
                },
            )
            .unwrap();
            let n = s.mesh.n_vertices() as f64;
            assert!((n / target as f64 - 1.0).abs() < 0.15, "{n} for {target}");
            // Full turn: the seam is closed, every cell is a quad.
            let (r, c) = (s.grid.rows, s.grid.cols);
            assert_eq!(s.mesh.n_triangles(), 2 * (r - 1) * c);
            let normals = s.mesh.vertex_normals();
            for (p, nv) in s.mesh.positions.iter().zip(&normals) {
                let radial = [p[0] - 10.0, p[1] - 20.0, 0.0];
                assert!(dot(radial, *nv) > 0.9 * norm(radial));
                assert!((norm(radial) - 50.0).abs() < 1.0);
            }
            // Colours are interpolated from the source.
            let cols = s.mesh.colors.as_ref().unwrap();
            for (p, cv) in s.mesh.positions.iter().zip(cols).step_by(37) {
                assert!((cv[0] as f64 - p[2] / 100.0).abs() < 0.01);
            }
        }
    }

    #[test]
    fn partial_range_and_depth_discontinuities() {
        // A sphere in front of a larger cylinder, both about the same axis:
        // rays see the sphere in front of the cylinder; quads spanning the
        // jump between them must not be triangulated.
        let mut m = cylinder(0.0, 0.0, 80.0, 200.0, 80, 240);
        let s = sphere([0.0, 100.0, 100.0], 25.0, 60, 120);
        let off = m.positions.len() as u32;
        m.positions.extend(&s.positions);
        m.colors = None;
        m.triangles.extend(
            s.triangles
                .iter()
                .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
        );
        let sc = scan(
            &m,
            &ScanOptions {
                target_vertices: 20_000,
                theta_range_deg: (-60.0, 60.0),
                axis: Some([0.0, 0.0]),
                ..Default::default()
            },
        )
        .unwrap();
        let on_sphere = |p: [f64; 3]| (dist(p, [0.0, 100.0, 100.0]) - 25.0).abs() < 1.0;
        let n_sphere = sc.mesh.positions.iter().filter(|&&p| on_sphere(p)).count();
        assert!(n_sphere > 100);
        for t in &sc.mesh.triangles {
            let k = t
                .iter()
                .filter(|&&v| on_sphere(sc.mesh.positions[v as usize]))
                .count();
            assert!(k == 0 || k == 3, "a triangle spans the depth jump");
        }
        // Every vertex lies in the angle range about the given axis.
        for p in &sc.mesh.positions {
            let th = p[0].atan2(p[1]).to_degrees();
            assert!(th.abs() <= 60.5, "{th}");
        }
        assert!(sc.mesh.colors.is_none());
    }

    #[test]
    fn back_faces_are_not_seen() {
        // A hemisphere shell open toward -y, scanned from behind: without
        // culling the rays see its inside.
        let full = sphere([0.0, 0.0, 50.0], 40.0, 60, 120);
        let mut m = full.clone();
        m.triangles.retain(|t| {
            let c = t
                .iter()
                .map(|&v| full.positions[v as usize][1])
                .sum::<f64>();
            c > 0.0
        });
        let opts = ScanOptions {
            target_vertices: 3000,
            theta_range_deg: (150.0, 210.0),
            axis: Some([0.0, 0.0]),
            ..Default::default()
        };
        assert!(scan(&m, &opts).is_err());
        let seen = scan(
            &m,
            &ScanOptions {
                cull_back_faces: false,
                ..opts
            },
        )
        .unwrap();
        assert!(seen.mesh.n_vertices() > 1000);
    }

    #[test]
    fn spikes_and_determinism() {
        let m = sphere([0.0, 0.0, 0.0], 50.0, 80, 160);
        let centre = [0.0, 50.0, 0.0];
        let opts = ScanOptions {
            target_vertices: 6000,
            seed: 11,
            spike_centres: vec![centre, [10.0, 48.0, 10.0]],
            spikes_per_centre: 5,
            ..Default::default()
        };
        let a = scan(&m, &opts).unwrap();
        let b = scan(&m, &opts).unwrap();
        assert_eq!(a, b);
        let c = scan(
            &m,
            &ScanOptions {
                seed: 12,
                ..opts.clone()
            },
        )
        .unwrap();
        assert_ne!(a.mesh.positions, c.mesh.positions);
        // The same rays hit the same points; only the errors differ.
        assert_eq!(a.source, c.source);
        // Spikes: displaced toward +y by 3 to 8 mm, near the centres.
        let spiked: Vec<usize> = a
            .mesh
            .positions
            .iter()
            .zip(&a.source)
            .enumerate()
            .filter(|(_, (p, s))| dist(**p, source_point(&m, **s)) > 1.0)
            .map(|(i, _)| i)
            .collect();
        assert_eq!(spiked.len(), 10);
        for &i in &spiked {
            let d = sub(a.mesh.positions[i], source_point(&m, a.source[i]));
            assert!(d[1] > 2.5 && d[1] < 8.6, "{d:?}");
            let q = source_point(&m, a.source[i]);
            assert!(dist(q, centre) < 8.0 || dist(q, [10.0, 48.0, 10.0]) < 8.0);
        }
        // Spiked vertices stay in triangles.
        let used: std::collections::HashSet<u32> =
            a.mesh.triangles.iter().flatten().copied().collect();
        assert!(spiked.iter().all(|&i| used.contains(&(i as u32))));
    }

    fn samples() -> std::path::PathBuf {
        let dir = std::env::var("FACECORPUS_SAMPLES")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|_| {
                std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"))
            });
        assert!(
            dir.is_dir(),
            "sample data not found at {} (set FACECORPUS_SAMPLES to the shared data folder)",
            dir.display()
        );
        dir
    }

    #[test]
    fn scans_a_real_face_with_known_correspondence() {
        // SIMPOP faces share the MeshMonk template's topology; their frame
        // is +y up, +z front (the nose tip has the largest z).
        let dir = samples().join("meshmonk/simulated");
        let frame =
            crate::frame::FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0)
                .unwrap();
        let load = |name: &str| {
            let mut m =
                crate::io::read_mesh(&dir.join(name), None, &crate::io::ReadOptions::default())
                    .unwrap();
            for p in &mut m.positions {
                *p = frame.apply(*p);
            }
            m
        };
        let a = load("SIMPOP_01.obj");
        let b = load("SIMPOP_02.obj");
        assert_eq!(a.triangles, b.triangles);
        let s = scan(
            &a,
            &ScanOptions {
                target_vertices: 15_000,
                noise_sigma: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let n = s.mesh.n_vertices() as f64;
        assert!((n / 15_000.0 - 1.0).abs() < 0.15, "{n}");
        // The source barycentrics reproduce the scan on the scanned face ...
        let on_a = s.source_points(&a).unwrap();
        for (p, q) in s.mesh.positions.iter().zip(&on_a) {
            assert!(dist(*p, *q) < 1e-9);
        }
        // ... and give the corresponding points on another face.
        let on_b = s.source_points(&b).unwrap();
        // SIMPOP faces are offset from each other; apart from the mean
        // offset they differ by a shape change of a few mm.
        let d: Vec<[f64; 3]> = on_a.iter().zip(&on_b).map(|(p, q)| sub(*q, *p)).collect();
        let mean = d
            .iter()
            .fold([0.0; 3], |acc, v| mesh::add(acc, mesh::scale(*v, 1.0 / n)));
        let rms = (d
            .iter()
            .map(|v| dot(sub(*v, mean), sub(*v, mean)))
            .sum::<f64>()
            / n)
            .sqrt();
        assert!(rms > 0.5 && rms < 15.0, "shape difference {rms} mm");
        // Outward: the nose tip region faces the viewer.
        let normals = s.mesh.vertex_normals();
        let axis = s.grid.axis;
        let inward = s
            .mesh
            .positions
            .iter()
            .zip(&normals)
            .filter(|(p, nv)| dot([p[0] - axis[0], p[1] - axis[1], 0.0], **nv) < 0.0)
            .count();
        assert!(inward * 100 < s.mesh.n_vertices(), "{inward} inward");
        assert!(s.source_points(&Mesh::default()).is_err());
    }

    #[test]
    fn bad_input_is_reported() {
        let m = sphere([0.0, 0.0, 0.0], 50.0, 20, 40);
        let bad = |o: ScanOptions| scan(&m, &o).unwrap_err().to_string();
        assert!(bad(ScanOptions {
            target_vertices: 0,
            ..Default::default()
        })
        .contains("target"));
        assert!(bad(ScanOptions {
            noise_sigma: -1.0,
            ..Default::default()
        })
        .contains("noise"));
        assert!(bad(ScanOptions {
            theta_range_deg: (10.0, -10.0),
            ..Default::default()
        })
        .contains("theta"));
        let flat = Mesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]],
            vec![[0, 1, 2]],
        );
        assert!(scan(&flat, &ScanOptions::default()).is_err());
        assert!(scan(&Mesh::default(), &ScanOptions::default()).is_err());
    }
}
