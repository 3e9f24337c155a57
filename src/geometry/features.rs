//! All per-vertex features of a face in one call, and their Parquet table.
//!
//! [`compute_features`] runs, on one mesh: consistent orientation and
//! vertex normals ([`super::normals`]), principal curvatures, Gaussian and
//! mean curvature and the shape index ([`super::curvature`]), colour as HSV
//! ([`super::color`]), and, unless `hks.eigenpairs = 0`, the cotangent
//! Laplacian ([`super::laplacian`]), its smallest eigenpairs
//! ([`super::spectral`], through a simplified copy of the mesh by default,
//! [`super::coarse`]) and the heat-kernel signatures ([`super::hks`]).
//! Values carry the mesh's units: curvature in 1/unit, HKS in 1/unit²,
//! times in unit² (mm in the pipeline). [`local_features`] is the cheap
//! part alone (no spectrum). [`feature_table`] lays the result out as the
//! per-vertex table that users who study descriptors can export.
//!
//! The parameters are the recipe's `[features]` table; defaults are the
//! thesis's values (100 eigenpairs, 100 time steps), except that the
//! eigenpairs of a scan over 16,000 vertices are solved on a copy
//! simplified to 8,000 (`features.eigen.coarse_vertices`).

use super::coarse::coarse_eigen;
use super::color::vertex_hsv;
use super::curvature::{principal_curvatures, shape_index};
use super::hks::{heat_kernel_signature, heat_times, Hks, HksParams};
use super::laplacian::{cotan_laplacian, LaplacianParams};
use super::normals::{orient, vertex_normals, NormalParams, OrientReport};
use super::spectral::{laplace_beltrami_eigen, EigenInfo, EigenParams};
use super::topology::EdgeTopology;
use crate::error::{Error, Result};
use crate::io::parquet::{Column, Table};
use crate::limits;
use crate::mesh::Mesh;
use serde::{Deserialize, Serialize};

/// Feature settings (`[features]` in the recipe).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureParams {
    /// `features.normals`.
    pub normals: NormalParams,
    /// `features.laplacian`.
    pub laplacian: LaplacianParams,
    /// `features.eigen`.
    pub eigen: EigenParams,
    /// `features.hks`.
    pub hks: HksParams,
}

impl FeatureParams {
    /// The bounds of `[features]`: the eigensolver's sizes (`hks` and
    /// `block_size` are bounded by their own checks; [`crate::limits`]).
    pub fn check_bounds(&self) -> crate::Result<()> {
        limits::count(
            "features.eigen.subspace",
            self.eigen.subspace as u64,
            0,
            limits::EIGEN_SUBSPACE,
        )?;
        limits::count(
            "features.eigen.max_restarts",
            self.eigen.max_restarts as u64,
            1,
            limits::EIGEN_RESTARTS,
        )
    }

    /// Checks every part; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        self.laplacian.validate()?;
        self.eigen.validate()?;
        self.hks.validate()
    }
}

/// Facts about the mesh and the computation, for the face's report.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FeatureReport {
    /// What orientation did.
    pub orientation: OrientReport,
    /// Edges with one triangle.
    pub boundary_edges: usize,
    /// Edges with more than two triangles.
    pub non_manifold_edges: usize,
    /// Vertices in no triangle.
    pub isolated_vertices: usize,
    /// Vertices without a normal (zero vector reported).
    pub undefined_normals: usize,
    /// Vertices without a curvature estimate (zeros reported).
    pub undefined_curvatures: usize,
    /// Edge-length increase of the Laplacian's mollification (0 when none).
    pub mollify_delta: f64,
    /// The eigensolver's statistics, when the spectrum was computed.
    pub eigen: Option<EigenInfo>,
}

/// Per-vertex features of one mesh (vectors indexed by vertex).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VertexFeatures {
    /// Unit outward normals (zero where undefined).
    pub normals: Vec<[f64; 3]>,
    /// Maximum principal curvature.
    pub k1: Vec<f64>,
    /// Minimum principal curvature.
    pub k2: Vec<f64>,
    /// Direction of `k1`.
    pub dir1: Vec<[f64; 3]>,
    /// Direction of `k2`.
    pub dir2: Vec<[f64; 3]>,
    /// Gaussian curvature `k1 k2`.
    pub gaussian: Vec<f64>,
    /// Mean curvature `(k1 + k2) / 2`.
    pub mean: Vec<f64>,
    /// Shape index in `[0, 1]` (1 cap, 0 cup).
    pub shape_index: Vec<f64>,
    /// Hue, saturation, value, when the mesh has colours.
    pub hsv: Option<Vec<[f64; 3]>>,
    /// True on the mesh boundary (a vertex of an edge with one triangle),
    /// where the curvature estimate is one-sided and least reliable.
    pub boundary: Vec<bool>,
    /// The Laplace-Beltrami eigenvalues used, ascending (empty when off).
    pub eigenvalues: Vec<f64>,
    /// Heat-kernel signatures (`None` when `hks.eigenpairs = 0`).
    pub hks: Option<Hks>,
    /// Report.
    pub report: FeatureReport,
}

/// Normals, curvatures, shape index and colour (no spectrum).
pub fn local_features(mesh: &Mesh, normals: &NormalParams) -> Result<VertexFeatures> {
    mesh.validate("features")?;
    let n = mesh.n_vertices();
    let topo = EdgeTopology::new(n, &mesh.triangles);
    let (tris, orientation) = orient(&mesh.positions, &mesh.triangles, &topo, normals.orientation);
    let nrm = vertex_normals(&mesh.positions, &tris, normals.weighting);
    let curv = principal_curvatures(&mesh.positions, &tris, &nrm.normals);
    let (ring_off, _) = topo.vertex_rings(false);
    let isolated = (0..n).filter(|&v| ring_off[v] == ring_off[v + 1]).count();
    let report = FeatureReport {
        orientation,
        boundary_edges: topo.n_boundary_edges(),
        non_manifold_edges: topo.n_non_manifold_edges(),
        isolated_vertices: isolated,
        undefined_normals: nrm.undefined,
        undefined_curvatures: curv.undefined,
        ..FeatureReport::default()
    };
    let gaussian = curv.gaussian();
    let mean = curv.mean();
    let si = curv
        .k1
        .iter()
        .zip(&curv.k2)
        .map(|(&a, &b)| shape_index(a, b))
        .collect();
    Ok(VertexFeatures {
        normals: nrm.normals,
        k1: curv.k1,
        k2: curv.k2,
        dir1: curv.dir1,
        dir2: curv.dir2,
        gaussian,
        mean,
        shape_index: si,
        hsv: vertex_hsv(mesh.colors.as_deref()),
        boundary: topo.boundary_vertices(),
        eigenvalues: Vec::new(),
        hks: None,
        report,
    })
}

/// Every feature of `mesh` (see the module documentation). Fails on an
/// invalid mesh or parameters, a mesh without area, or a spectrum that does
/// not converge, with a message that says which.
pub fn compute_features(mesh: &Mesh, params: &FeatureParams) -> Result<VertexFeatures> {
    params
        .validate()
        .map_err(|e| Error::setting("features", e.into_message()))?;
    let mut f = local_features(mesh, &params.normals)?;
    if params.hks.eigenpairs == 0 {
        return Ok(f);
    }
    let lap = cotan_laplacian(&mesh.positions, &mesh.triangles, &params.laplacian)?;
    let eig = if params.eigen.coarse_vertices > 0 {
        let (mut eig, coarse) = coarse_eigen(
            &mesh.positions,
            &mesh.triangles,
            &lap,
            params.hks.eigenpairs,
            params.eigen.coarse_vertices,
            &params.laplacian,
            &params.eigen,
        )?;
        eig.info.coarse_vertices = coarse.map_or(0, |c| c.vertices);
        eig
    } else {
        laplace_beltrami_eigen(&lap, params.hks.eigenpairs, &params.eigen)?
    };
    let times = heat_times(&eig.values, params.hks.steps)?;
    let hks = heat_kernel_signature(&eig, &times, params.hks.zero_modes, params.hks.scaling);
    f.report.mollify_delta = lap.mollify_delta;
    f.report.eigen = Some(eig.info);
    f.eigenvalues = eig.values;
    f.hks = Some(hks);
    Ok(f)
}

/// The per-vertex feature table: `vertex` (u32), `nx, ny, nz, k1, k2,
/// gaussian, mean, shape_index` (f32), `hue, saturation, value` (f64, null
/// when the mesh has no colours), `boundary` (bool) and `hks_000,
/// hks_001, ...` (f32, one per time step, absent when the spectrum is
/// off). Values as in [`VertexFeatures`].
pub fn feature_table(f: &VertexFeatures) -> Table {
    let n = f.k1.len();
    let f32col = |x: &[f64]| Column::F32(x.iter().map(|&v| v as f32).collect());
    let normal = |k: usize| Column::F32(f.normals.iter().map(|p| p[k] as f32).collect());
    let hsv = |k: usize| {
        Column::OptF64(match &f.hsv {
            Some(c) => c.iter().map(|x| Some(x[k])).collect(),
            None => vec![None; n],
        })
    };
    let mut t = Table::new()
        .col("vertex", Column::U32((0..n as u32).collect()))
        .col("nx", normal(0))
        .col("ny", normal(1))
        .col("nz", normal(2))
        .col("k1", f32col(&f.k1))
        .col("k2", f32col(&f.k2))
        .col("gaussian", f32col(&f.gaussian))
        .col("mean", f32col(&f.mean))
        .col("shape_index", f32col(&f.shape_index))
        .col("hue", hsv(0))
        .col("saturation", hsv(1))
        .col("value", hsv(2))
        .col("boundary", Column::Bool(f.boundary.clone()));
    if let Some(h) = &f.hks {
        for s in 0..h.times.len() {
            // NaN where the step is not held (features read back from
            // their compact form hold only the steps later stages read).
            let col = (0..n).map(|v| h.value(v, s) as f32).collect();
            t = t.col(&format!("hks_{s:03}"), Column::F32(col));
        }
    }
    t
}

/// [`VertexFeatures`] in compact storage (the `features` cache entry):
/// per-vertex values as f32, and the heat-kernel
/// signature only at the time steps that later stages use. The pipeline
/// always goes through this form ([`CompactFeatures::new`] then
/// [`CompactFeatures::expand`]), so a face computed now and one read from
/// the cache see the same values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompactFeatures {
    /// Unit normals.
    pub normals: Vec<[f32; 3]>,
    /// `k1`, `k2`, Gaussian, mean curvature and shape index, per vertex.
    pub curvature: Vec<[f32; 5]>,
    /// Principal directions `dir1`, `dir2`, per vertex.
    pub directions: Vec<[f32; 6]>,
    /// HSV, when the mesh has colours.
    pub hsv: Option<Vec<[f32; 3]>>,
    /// Boundary flags.
    pub boundary: Vec<bool>,
    /// Eigenvalues used (empty when the spectrum is off).
    pub eigenvalues: Vec<f64>,
    /// All heat-kernel times (empty when off).
    pub hks_times: Vec<f64>,
    /// The kept time steps (indices into `hks_times`), increasing.
    pub hks_steps: Vec<u32>,
    /// `hks[v * hks_steps.len() + j]`: vertex `v` at step `hks_steps[j]`.
    pub hks: Vec<f32>,
    /// The report.
    pub report: FeatureReport,
}

impl CompactFeatures {
    /// Compacts `f`, keeping the heat-kernel steps in `keep` that exist.
    pub fn new(f: &VertexFeatures, keep: &[usize]) -> CompactFeatures {
        let n = f.k1.len();
        let f3 = |p: &[f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
        let (times, steps, hks) = match &f.hks {
            Some(h) => {
                let mut keep: Vec<usize> = keep
                    .iter()
                    .copied()
                    .filter(|&k| h.slot(k).is_some())
                    .collect();
                keep.sort_unstable();
                keep.dedup();
                let mut vals = Vec::with_capacity(n * keep.len());
                for v in 0..n {
                    for &k in &keep {
                        vals.push(h.value(v, k) as f32);
                    }
                }
                (
                    h.times.clone(),
                    keep.iter().map(|&k| k as u32).collect(),
                    vals,
                )
            }
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        CompactFeatures {
            normals: f.normals.iter().map(f3).collect(),
            curvature: (0..n)
                .map(|v| {
                    [
                        f.k1[v] as f32,
                        f.k2[v] as f32,
                        f.gaussian[v] as f32,
                        f.mean[v] as f32,
                        f.shape_index[v] as f32,
                    ]
                })
                .collect(),
            directions: f
                .dir1
                .iter()
                .zip(&f.dir2)
                .map(|(a, b)| {
                    [
                        a[0] as f32,
                        a[1] as f32,
                        a[2] as f32,
                        b[0] as f32,
                        b[1] as f32,
                        b[2] as f32,
                    ]
                })
                .collect(),
            hsv: f.hsv.as_ref().map(|c| c.iter().map(f3).collect()),
            boundary: f.boundary.clone(),
            eigenvalues: f.eigenvalues.clone(),
            hks_times: times,
            hks_steps: steps,
            hks,
            report: f.report.clone(),
        }
    }

    /// [`expand`](Self::expand) without the heat-kernel signatures (`hks`
    /// is `None`), for consumers that read none.
    pub fn expand_local(&self) -> VertexFeatures {
        let hks = CompactFeatures {
            hks_times: Vec::new(),
            hks_steps: Vec::new(),
            hks: Vec::new(),
            ..self.clone()
        };
        hks.expand()
    }

    /// Back to [`VertexFeatures`] (values rounded to f32): the
    /// heat-kernel signature holds the kept steps only, and the others
    /// read as NaN through [`Hks::value`] (no stage reads them: the
    /// pipeline keeps every step a later stage uses).
    pub fn expand(&self) -> VertexFeatures {
        let d3 = |p: &[f32; 3]| [p[0] as f64, p[1] as f64, p[2] as f64];
        let col = |k: usize| self.curvature.iter().map(|c| c[k] as f64).collect();
        let hks = if self.hks_times.is_empty() {
            None
        } else {
            // Only the kept steps are held: the others read as NaN
            // through `Hks::value`, and take no memory (training holds
            // the expanded features of every training face at once).
            Some(Hks {
                times: self.hks_times.clone(),
                steps: self.hks_steps.iter().map(|&k| k as usize).collect(),
                values: self.hks.iter().map(|&x| x as f64).collect(),
            })
        };
        VertexFeatures {
            normals: self.normals.iter().map(d3).collect(),
            k1: col(0),
            k2: col(1),
            dir1: self
                .directions
                .iter()
                .map(|d| [d[0] as f64, d[1] as f64, d[2] as f64])
                .collect(),
            dir2: self
                .directions
                .iter()
                .map(|d| [d[3] as f64, d[4] as f64, d[5] as f64])
                .collect(),
            gaussian: col(2),
            mean: col(3),
            shape_index: col(4),
            hsv: self.hsv.as_ref().map(|c| c.iter().map(d3).collect()),
            boundary: self.boundary.clone(),
            eigenvalues: self.eigenvalues.clone(),
            hks,
            report: self.report.clone(),
        }
    }
}

#[cfg(test)]
mod compact_tests {
    use super::*;
    use crate::geometry::primitives;

    #[test]
    fn compact_round_trip_keeps_the_kept_steps_and_marks_the_rest() {
        let mesh = primitives::icosphere(2, 1.0);
        let params = FeatureParams {
            hks: HksParams {
                eigenpairs: 10,
                steps: 5,
                ..HksParams::default()
            },
            ..FeatureParams::default()
        };
        let f = compute_features(&mesh, &params).unwrap();
        let c = CompactFeatures::new(&f, &[3, 0, 9]);
        assert_eq!(c.hks_steps, vec![0, 3]);
        let e = c.expand();
        let (h, he) = (f.hks.as_ref().unwrap(), e.hks.as_ref().unwrap());
        for v in 0..mesh.n_vertices() {
            for s in 0..5 {
                let (a, b) = (h.value(v, s), he.value(v, s));
                if s == 0 || s == 3 {
                    assert!(((a - b) / a).abs() < 1e-6, "{a} {b}");
                } else {
                    assert!(b.is_nan());
                }
            }
            assert!((f.k1[v] - e.k1[v]).abs() < 1e-6 * f.k1[v].abs().max(1.0));
            assert!(crate::mesh::dist(f.dir1[v], e.dir1[v]) < 1e-6);
            assert!(crate::mesh::dist(f.dir2[v], e.dir2[v]) < 1e-6);
        }
        // The expanded form holds the kept steps only.
        assert_eq!(he.steps, vec![0, 3]);
        assert_eq!(he.values.len(), 2 * mesh.n_vertices());
        assert_eq!(he.slot(3), Some(1));
        assert_eq!(he.slot(1), None);
        // Compacting the expanded form again gives the same storage; a
        // step it does not hold is left out.
        assert_eq!(CompactFeatures::new(&e, &[0, 3]), c);
        assert_eq!(CompactFeatures::new(&e, &[0, 1, 3]), c);
    }
}
