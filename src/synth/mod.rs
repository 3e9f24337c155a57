//! Synthetic faces with known dense correspondence: the built-in demo data
//! and the test fixtures.
//!
//! Three parts, each usable on its own:
//!
//! - [`face`]: a procedural, parametric face over canonical coordinates
//!   `(s, t)` (azimuth and height) in the canonical frame. Every anatomical
//!   point sits at the same `(s, t)` on every [`face::Identity`], so the
//!   true correspondence between any two faces, and the true position of
//!   each of the 16 landmarks, are known exactly.
//! - [`scanner`]: a virtual cylindrical laser scanner that re-samples any
//!   canonical-frame mesh (synthetic or real) into a new grid topology,
//!   with seeded noise along the rays and eye spikes, recording for every
//!   scan vertex the source point it measures.
//! - this module: whole faces and data sets. Face `k` of a data set is the
//!   identity drawn from `(seed, k)`, sampled densely, scanned (BJUT-like:
//!   about 65,000 vertices, noise 0.1 mm, spikes in both eyes), with its 16
//!   true landmarks and its *truth*: the reference's topology with vertex
//!   `i` at the true position, on this face, of the anatomical point that
//!   reference vertex `i` is. The reference is the mean identity sampled
//!   on a coarser `(s, t)` grid, so its topology differs from the scans'.
//!
//! [`stress`] makes the stress benchmark's test faces from either source:
//! held-out identities that differ from the training faces in one
//! controlled way each (scanner, pose, density, noise, holes, spikes,
//! expression).
//!
//! [`write_dataset`] writes a data set to a folder; faces are made in
//! parallel, and the files are byte-identical whatever the thread count,
//! since every face's randomness is seeded from `(seed, k)` alone.

pub mod face;
pub mod scanner;
pub mod sfm;
pub mod stress;

use crate::anatomy::Landmarks;
use crate::error::{Error, Result};
use crate::frame::Units;
use crate::mesh::Mesh;
use face::Identity;
use rayon::prelude::*;
use scanner::{Scan, ScanOptions};
use std::path::{Path, PathBuf};

/// The dense identity mesh that the scanner samples has this many
/// vertices per scan vertex, and at least [`SOURCE_MIN`]. Its chords bound
/// how far scan points lie from the analytic surface: at 100,000 vertices
/// (0.9 mm) about 0.15 mm at the sharpest features, far less elsewhere.
const SOURCE_OVERSAMPLE: f64 = 1.5;
/// The fewest vertices of the dense identity mesh.
const SOURCE_MIN: usize = 100_000;

/// The vertex count of the dense mesh scanned for `scan_vertices`.
fn dense_vertices(scan_vertices: usize) -> usize {
    ((scan_vertices as f64 * SOURCE_OVERSAMPLE).round() as usize).max(SOURCE_MIN)
}

/// Settings of a synthetic data set.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Number of faces.
    pub faces: usize,
    /// About how many vertices each scan has.
    pub scan_vertices: usize,
    /// About how many vertices the reference (and every truth mesh) has.
    pub reference_vertices: usize,
    /// Seed of the whole data set.
    pub seed: u64,
    /// Standard deviation (mm) of the scanner noise along its rays.
    pub noise_mm: f64,
    /// Spikes thrown toward the viewer in each eye of each scan.
    pub spikes_per_eye: usize,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            faces: 10,
            scan_vertices: 65_000,
            reference_vertices: 30_000,
            seed: 2018,
            noise_mm: 0.1,
            spikes_per_eye: 6,
        }
    }
}

/// One synthetic face, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthFace {
    /// The identity it was made from.
    pub identity: Identity,
    /// The scan (canonical frame, mm), with noise and spikes.
    pub scan: Mesh,
    /// Per scan vertex, the canonical coordinates `(s, t)` of the surface
    /// point it measures (see [`SynthScan::st`]).
    pub scan_st: Vec<(f64, f64)>,
    /// Its 16 true landmarks (mm).
    pub landmarks: Landmarks,
    /// Dense ground truth in the reference's topology (with colours).
    pub truth: Mesh,
}

/// What [`write_dataset`] wrote, for one face.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceSummary {
    /// The face's name, `face_000` and so on.
    pub name: String,
    /// Scan vertices.
    pub scan_vertices: usize,
    /// Scan triangles.
    pub scan_triangles: usize,
}

/// What [`write_dataset`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSummary {
    /// The faces, in order.
    pub faces: Vec<FaceSummary>,
    /// Vertices of the reference (and of every truth mesh).
    pub reference_vertices: usize,
    /// Triangles of the reference.
    pub reference_triangles: usize,
    /// Every file written, in a fixed order (reference first, then per face
    /// scan, landmarks and truth).
    pub files: Vec<PathBuf>,
}

/// SplitMix64's output function.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of stream `stream` of face `k` in a data set seeded `seed`.
pub(crate) fn face_seed(seed: u64, k: usize, stream: u64) -> u64 {
    splitmix(splitmix(splitmix(seed) ^ k as u64) ^ stream)
}

/// The seed that draws the identity of face `k` of a data set seeded
/// `seed` (stream 1).
pub fn identity_seed(seed: u64, k: usize) -> u64 {
    face_seed(seed, k, 1)
}

/// The identity of face `k` of a data set seeded `seed`.
pub fn identity(seed: u64, k: usize) -> Identity {
    Identity::random(identity_seed(seed, k))
}

fn check(opts: &SynthOptions) -> Result<()> {
    if opts.scan_vertices < 100 || opts.scan_vertices > 2_000_000 {
        return Err(Error::setting(
            "synthetic data options",
            format!(
                "scan_vertices must be between 100 and 2,000,000, not {}",
                opts.scan_vertices
            ),
        ));
    }
    if opts.reference_vertices < 100 || opts.reference_vertices > 5_000_000 {
        return Err(Error::setting(
            "synthetic data options",
            format!(
                "reference_vertices must be between 100 and 5,000,000, not {}",
                opts.reference_vertices
            ),
        ));
    }
    if !(opts.noise_mm.is_finite() && opts.noise_mm >= 0.0) {
        return Err(Error::setting(
            "synthetic data options",
            format!("noise_mm must be >= 0, not {}", opts.noise_mm),
        ));
    }
    Ok(())
}

/// The reference face: the mean identity sampled on the `(s, t)` grid of
/// about `opts.reference_vertices` vertices (with colours), and its 16
/// true landmarks (on the analytic surface, so within the grid's chords of
/// the mesh, not snapped to vertices).
pub fn reference(opts: &SynthOptions) -> (Mesh, Landmarks) {
    let id = Identity::mean();
    let (mesh, _) = face::sample_grid(&id, opts.reference_vertices);
    (mesh, face::landmarks(&id))
}

/// A synthetic scan with its exact correspondence.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthScan {
    /// The scan and its source points on the dense mesh it scanned.
    pub scan: Scan,
    /// Per scan vertex, the canonical coordinates `(s, t)` of the surface
    /// point it measures (interpolated over the dense mesh's triangle, so
    /// exact to within its chords, about 0.1 mm).
    pub st: Vec<(f64, f64)>,
}

/// Scans `id`'s face as face `k` of the data set: a dense `(s, t)` sample
/// through the virtual scanner, with the data set's noise and eye spikes.
pub fn scan_identity(id: &Identity, k: usize, opts: &SynthOptions) -> Result<SynthScan> {
    check(opts)?;
    let (dense, dense_st) = face::sample_grid(id, dense_vertices(opts.scan_vertices));
    let eyes = face::eye_centres_st().map(|(s, t)| face::position(id, s, t));
    let scan_opts = scan_options(opts, face_seed(opts.seed, k, 2), eyes.to_vec());
    scan_dense(&dense, &dense_st, &scan_opts)
}

/// The scanner settings of a synthetic data set's face: `opts`'s count,
/// noise and spikes per centre, seeded `seed`.
fn scan_options(opts: &SynthOptions, seed: u64, spike_centres: Vec<[f64; 3]>) -> ScanOptions {
    ScanOptions {
        target_vertices: opts.scan_vertices,
        seed,
        noise_sigma: opts.noise_mm,
        spike_centres,
        spikes_per_centre: opts.spikes_per_eye,
        ..ScanOptions::default()
    }
}

/// Scans a dense identity mesh whose vertices have canonical coordinates
/// `dense_st`, and carries them to the scan vertices.
fn scan_dense(dense: &Mesh, dense_st: &[(f64, f64)], scan_opts: &ScanOptions) -> Result<SynthScan> {
    let scan = scanner::scan(dense, scan_opts)?;
    let st = scan
        .source
        .iter()
        .map(|&(tri, b)| {
            let t = dense.triangles[tri as usize];
            let (mut s, mut tt) = (0.0, 0.0);
            for k in 0..3 {
                s += b[k] * dense_st[t[k] as usize].0;
                tt += b[k] * dense_st[t[k] as usize].1;
            }
            (s, tt)
        })
        .collect();
    Ok(SynthScan { scan, st })
}

/// The truth mesh of `id` in the topology of `reference` whose vertices
/// have canonical coordinates `reference_st`.
fn truth(id: &Identity, reference: &Mesh, reference_st: &[(f64, f64)]) -> Mesh {
    Mesh {
        positions: reference_st
            .iter()
            .map(|&(s, t)| face::position(id, s, t))
            .collect(),
        triangles: reference.triangles.clone(),
        colors: Some(
            reference_st
                .iter()
                .map(|&(s, t)| face::color(id, s, t))
                .collect(),
        ),
    }
}

fn face_with(
    k: usize,
    opts: &SynthOptions,
    reference: &Mesh,
    reference_st: &[(f64, f64)],
) -> Result<SynthFace> {
    let id = identity(opts.seed, k);
    let scanned = scan_identity(&id, k, opts)?;
    Ok(SynthFace {
        scan: scanned.scan.mesh,
        scan_st: scanned.st,
        landmarks: face::landmarks(&id),
        truth: truth(&id, reference, reference_st),
        identity: id,
    })
}

/// Face `k` of the data set described by `opts`, in memory. Fails only on
/// invalid options.
pub fn generate_face(k: usize, opts: &SynthOptions) -> Result<SynthFace> {
    check(opts)?;
    let (reference, st) = face::sample_grid(&Identity::mean(), opts.reference_vertices);
    face_with(k, opts, &reference, &st)
}

/// The name of face `k`: `face_000`, `face_001`, ...
pub fn face_name(k: usize) -> String {
    format!("face_{k:03}")
}

/// Writes one face's files into `dir` as [`write_dataset`] does:
/// `<name>.txt` (BJUT text scan), `<name>.landmarks.json` and
/// `<name>.truth.off`; returns their paths.
pub fn write_face(dir: &Path, name: &str, f: &SynthFace) -> Result<[PathBuf; 3]> {
    let scan = dir.join(format!("{name}.txt"));
    let lm = dir.join(format!("{name}.landmarks.json"));
    let truth = dir.join(format!("{name}.truth.off"));
    crate::io::write_mesh(&scan, &f.scan)?;
    crate::io::landmarks::write(&lm, Units::Mm, &f.landmarks)?;
    crate::io::write_mesh(&truth, &f.truth)?;
    Ok([scan, lm, truth])
}

/// Writes a synthetic data set to `dir` (created if missing):
/// `reference.off` and `reference.landmarks.json`, then per face `k`
/// (named by [`face_name`]) the scan `face_000.txt` (BJUT text, canonical
/// frame, mm), its true landmarks `face_000.landmarks.json` and its dense
/// truth `face_000.truth.off`. Every file is written atomically; the bytes
/// do not depend on the number of threads.
pub fn write_dataset(dir: &Path, opts: &SynthOptions) -> Result<DatasetSummary> {
    check(opts)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let id = Identity::mean();
    let (reference, st) = face::sample_grid(&id, opts.reference_vertices);
    let ref_mesh = dir.join("reference.off");
    let ref_lm = dir.join("reference.landmarks.json");
    crate::io::write_mesh(&ref_mesh, &reference)?;
    crate::io::landmarks::write(&ref_lm, Units::Mm, &face::landmarks(&id))?;
    let per_face: Vec<(FaceSummary, [PathBuf; 3])> = (0..opts.faces)
        .into_par_iter()
        .map(|k| {
            let f = face_with(k, opts, &reference, &st)?;
            let name = face_name(k);
            let paths = write_face(dir, &name, &f)?;
            let summary = FaceSummary {
                name,
                scan_vertices: f.scan.n_vertices(),
                scan_triangles: f.scan.n_triangles(),
            };
            Ok((summary, paths))
        })
        .collect::<Result<_>>()?;
    let mut files = vec![ref_mesh, ref_lm];
    let mut faces = Vec::with_capacity(per_face.len());
    for (summary, paths) in per_face {
        faces.push(summary);
        files.extend(paths);
    }
    Ok(DatasetSummary {
        faces,
        reference_vertices: reference.n_vertices(),
        reference_triangles: reference.n_triangles(),
        files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::LandmarkName;
    use crate::geometry::spatial::SurfaceIndex;
    use crate::mesh::{dist, dot};

    fn small() -> SynthOptions {
        SynthOptions {
            faces: 3,
            scan_vertices: 20_000,
            reference_vertices: 5_000,
            ..Default::default()
        }
    }

    #[test]
    fn truth_is_the_identity_at_the_reference_st() {
        let opts = small();
        let f = generate_face(1, &opts).unwrap();
        let (reference, lm) = reference(&opts);
        let (_, st) = face::sample_grid(&Identity::mean(), opts.reference_vertices);
        assert_eq!(f.truth.triangles, reference.triangles);
        assert_eq!(f.truth.n_vertices(), reference.n_vertices());
        let id = identity(opts.seed, 1);
        assert_eq!(f.identity, id);
        for (i, &(s, t)) in st.iter().enumerate() {
            assert_eq!(f.truth.positions[i], face::position(&id, s, t));
            assert_eq!(
                reference.positions[i],
                face::position(&Identity::mean(), s, t)
            );
        }
        assert_eq!(lm, face::landmarks(&Identity::mean()));
        assert_eq!(f.landmarks, face::landmarks(&id));
        assert_eq!(f.landmarks.len(), 16);
        assert_eq!(f.scan_st.len(), f.scan.n_vertices());
        // The face differs from the mean in shape, not just by a shift.
        let d: Vec<f64> = f
            .truth
            .positions
            .iter()
            .zip(&reference.positions)
            .map(|(a, b)| dist(*a, *b))
            .collect();
        let max = d.iter().cloned().fold(0.0, f64::max);
        let min = d.iter().cloned().fold(f64::MAX, f64::min);
        assert!(max - min > 3.0, "{min} .. {max}");
    }

    #[test]
    fn scan_lies_on_the_analytic_face_with_its_landmarks() {
        let opts = small();
        let id = identity(opts.seed, 0);
        let scanned = scan_identity(&id, 0, &opts).unwrap();
        let m = &scanned.scan.mesh;
        let n = m.n_vertices() as f64;
        assert!(
            (n / opts.scan_vertices as f64 - 1.0).abs() < 0.15,
            "{n} vertices"
        );
        m.validate("scan").unwrap();
        assert!(m.colors.is_some());
        // Each scan vertex against the analytic surface at the (s, t) of its
        // source point: within the noise (6 sigma) plus the dense mesh's
        // chords, except the spikes.
        let (dense, _) = face::sample_grid(&id, dense_vertices(opts.scan_vertices));
        let on_dense = scanned.scan.source_points(&dense).unwrap();
        let (mut far, mut sharp) = (0, 0);
        for ((p, &(s_, t_)), d0) in m.positions.iter().zip(&scanned.st).zip(&on_dense) {
            let q = face::position(&id, s_, t_);
            // The dense mesh's chords: 0.15 mm but at the nostril rims.
            let chord = dist(q, *d0);
            assert!(chord < 0.3, "chord error {chord} at ({s_}, {t_})");
            sharp += usize::from(chord > 0.15);
            let d = dist(*p, q);
            if d > 6.0 * opts.noise_mm + 0.25 {
                far += 1;
                assert!(p[1] > q[1] + 2.0, "off by {d} mm at {p:?}");
            }
        }
        assert!(far <= 2 * opts.spikes_per_eye, "{far} far vertices");
        assert!(
            sharp * 1000 < m.n_vertices(),
            "{sharp} vertices on sharp chords"
        );
        // The landmarks are on the scanned surface.
        let scan_index = SurfaceIndex::new(m).unwrap();
        for (name, p) in &face::landmarks(&id).0 {
            let d = scan_index.closest(*p).t;
            assert!(d < 1.0, "{name} is {d} mm from the scan");
        }
    }

    #[test]
    fn scan_triangles_are_outward() {
        let opts = small();
        let id = identity(opts.seed, 2);
        let scanned = scan_identity(&id, 2, &opts).unwrap();
        let m = &scanned.scan.mesh;
        let (lo, hi) = m.bounds().unwrap();
        assert!(hi[2] - lo[2] > 190.0);
        let n = m.vertex_normals();
        let c = scanned.scan.grid.axis;
        let (mut good, mut bad) = (0, 0);
        for (p, nv) in m.positions.iter().zip(&n) {
            if *nv == [0.0; 3] {
                continue;
            }
            if dot([p[0] - c[0], p[1] - c[1], 0.0], *nv) > 0.0 {
                good += 1;
            } else {
                bad += 1;
            }
        }
        // A handful of spiked or grazing vertices may tilt.
        assert!(bad * 1000 < good, "{bad} inward of {good}");
        // The nose tip's normal faces the viewer.
        let tip = face::landmarks(&id).get(LandmarkName::Pronasal).unwrap();
        let i = (0..m.n_vertices())
            .min_by(|&a, &b| dist(m.positions[a], tip).total_cmp(&dist(m.positions[b], tip)))
            .unwrap();
        assert!(n[i][1] > 0.8, "{:?}", n[i]);
    }

    #[test]
    fn same_seed_same_faces_different_seed_different_faces() {
        let opts = SynthOptions {
            scan_vertices: 5_000,
            reference_vertices: 1_000,
            ..small()
        };
        let a = generate_face(0, &opts).unwrap();
        assert_eq!(a, generate_face(0, &opts).unwrap());
        let b = generate_face(1, &opts).unwrap();
        assert_ne!(a.scan, b.scan);
        let c = generate_face(
            0,
            &SynthOptions {
                seed: 7,
                ..opts.clone()
            },
        )
        .unwrap();
        assert_ne!(a.scan.positions, c.scan.positions);
        assert_ne!(a.truth.positions, c.truth.positions);
        assert_ne!(a.landmarks, c.landmarks);
    }

    #[test]
    fn dataset_is_written_and_independent_of_threads() {
        let opts = SynthOptions {
            faces: 3,
            scan_vertices: 4_000,
            reference_vertices: 1_000,
            ..Default::default()
        };
        let base = std::env::temp_dir().join(format!("facecorpus-synth-{}", std::process::id()));
        let one = base.join("one");
        let many = base.join("many");
        let s1 = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| write_dataset(&one, &opts))
            .unwrap();
        let s4 = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap()
            .install(|| write_dataset(&many, &opts))
            .unwrap();
        assert_eq!(s1.faces, s4.faces);
        assert_eq!(s1.files.len(), 2 + 3 * 3);
        for (f1, f4) in s1.files.iter().zip(&s4.files) {
            assert_eq!(f1.file_name(), f4.file_name());
            let b1 = std::fs::read(f1).unwrap();
            assert!(!b1.is_empty());
            assert_eq!(b1, std::fs::read(f4).unwrap(), "{}", f1.display());
        }
        let names: Vec<String> = s1
            .files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names[0], "reference.off");
        assert_eq!(names[1], "reference.landmarks.json");
        assert_eq!(names[2], "face_000.txt");
        assert_eq!(names[3], "face_000.landmarks.json");
        assert_eq!(names[4], "face_000.truth.off");
        // The files read back as what was generated.
        let f1 = generate_face(1, &opts).unwrap();
        let read = crate::io::ReadOptions::default();
        let scan = crate::io::read_mesh(&one.join("face_001.txt"), None, &read).unwrap();
        assert_eq!(scan.n_vertices(), f1.scan.n_vertices());
        assert_eq!(scan.triangles, f1.scan.triangles);
        for (p, q) in scan.positions.iter().zip(&f1.scan.positions) {
            assert!(dist(*p, *q) < 1e-3);
        }
        let truth = crate::io::read_mesh(&one.join("face_001.truth.off"), None, &read).unwrap();
        assert_eq!(truth.triangles, f1.truth.triangles);
        let lm = crate::io::landmarks::read(&one.join("face_001.landmarks.json")).unwrap();
        assert_eq!(lm.units, Units::Mm);
        for (name, p) in &f1.landmarks.0 {
            assert!(dist(lm.landmarks.get(*name).unwrap(), *p) < 1e-6, "{name}");
        }
        std::fs::remove_dir_all(&base).ok();
    }

    #[test]
    fn bad_options_are_refused() {
        let bad = SynthOptions {
            noise_mm: f64::NAN,
            ..small()
        };
        assert!(generate_face(0, &bad).is_err());
        let bad = SynthOptions {
            scan_vertices: 0,
            ..small()
        };
        assert!(generate_face(0, &bad)
            .unwrap_err()
            .to_string()
            .contains("scan_vertices"));
    }
}
