//! Geometry on triangle meshes: smoothing, normalisation, spatial queries,
//! and the per-vertex features and spike removal of the landmark and
//! correspondence steps.
//!
//! - [`smooth`]: Taubin's lambda|mu smoothing (thesis 3.2.2).
//! - [`normalise`]: scaling a face to unit height (thesis 3.2.2).
//! - [`depthmap`]: the front-most height over the `xz` grid (the trained
//!   detector's relief features).
//! - [`spatial`]: closest-point and ray queries over a bounding-volume hierarchy.
//! - [`kdtree`]: nearest-vertex queries over a static k-d tree (the pose search).
//! - [`features`]: every per-vertex feature of a face in one call, and its
//!   Parquet table (the `features` stage).
//! - [`topology`]: unique edges, edge-triangle incidence and vertex rings.
//! - [`normals`]: consistent outward orientation and weighted vertex normals.
//! - [`curvature`]: principal curvatures and directions (Rusinkiewicz 2004),
//!   Gaussian and mean curvature, shape index (thesis eq. 4.2).
//! - [`laplacian`]: cotangent stiffness matrix (faer, sparse) and lumped mass.
//! - [`spectral`]: Laplace-Beltrami eigenpairs (shift-invert block Lanczos).
//! - [`hks`]: heat-kernel signatures (thesis 3.2.2).
//! - [`color`]: RGB to HSV per vertex.
//! - [`spikes`]: the thesis's spike removal along the front axis (5.2.1;
//!   the `despike` stage).
//! - [`primitives`]: icospheres, cylinders, height fields, subdivision.
//! - [`tps`]: thin-plate splines and Umeyama's similarity (the
//!   registration's warp, the landmark shape checks).

pub(crate) mod block;
pub mod coarse;
pub mod color;
pub mod curvature;
pub mod depthmap;
pub mod features;
pub mod hks;
pub mod kdtree;
pub mod laplacian;
pub mod normalise;
pub mod normals;
pub mod primitives;
pub mod smooth;
pub mod spatial;
pub mod spectral;
pub mod spikes;
pub mod topology;
pub mod tps;
