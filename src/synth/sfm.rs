//! The Surrey Face Model (shape only) as a source of faces with known
//! dense correspondence.
//!
//! The model (in `../shared/data/sfm/`, see its README) is a PCA of real
//! faces: a face is `mean + basis @ (c * sqrt(eigenvalues))` with
//! `c ~ N(0, 1)`, plus `expressions[k] * w` for an expression. Every face it
//! makes shares the mean's topology, so vertex *i* is the same anatomical
//! point on all of them; re-scanning a face with [`super::scanner`] gives a
//! new topology with known correspondence. Faces are returned in the
//! canonical frame (the model's +y up, +z front rotated to +z up, +y
//! front), in mm. `sfm_landmarks.json` names 12 of the 16 landmarks by
//! vertex index.

use crate::anatomy::{LandmarkName, Landmarks};
use crate::error::{Error, Result};
use crate::frame::FrameTransform;
use crate::io::npy;
use crate::mesh::Mesh;
use rand::Rng;
use rand_distr::StandardNormal;
use std::path::Path;

/// The loaded model.
#[derive(Debug, Clone)]
pub struct SurreyModel {
    mean: Vec<f64>,
    basis: Vec<f64>,
    stddev: Vec<f64>,
    expressions: Vec<Vec<f64>>,
    triangles: Vec<[u32; 3]>,
    landmarks: Vec<(LandmarkName, usize)>,
}

impl SurreyModel {
    /// Loads the model from its folder (`sfm_mean.npy`, `sfm_shape_basis.npy`,
    /// `sfm_eigenvalues.npy`, `sfm_triangles.npy`, `sfm_expressions.npy`,
    /// `sfm_landmarks.json`).
    pub fn load(dir: &Path) -> Result<Self> {
        let mean = npy::read(&dir.join("sfm_mean.npy"))?;
        let basis = npy::read(&dir.join("sfm_shape_basis.npy"))?;
        let eig = npy::read(&dir.join("sfm_eigenvalues.npy"))?;
        let tris = npy::read(&dir.join("sfm_triangles.npy"))?;
        let expr = npy::read(&dir.join("sfm_expressions.npy"))?;
        let n3 = mean.data.len();
        let k = eig.data.len();
        if basis.shape != vec![n3, k] || n3 % 3 != 0 || expr.shape.get(1) != Some(&n3) {
            return Err(Error::input(
                dir.display().to_string(),
                format!(
                    "inconsistent model arrays: mean {:?}, basis {:?}, eigenvalues {:?}, expressions {:?}",
                    mean.shape, basis.shape, eig.shape, expr.shape
                ),
            ));
        }
        let nv = (n3 / 3) as u32;
        let triangles: Vec<[u32; 3]> = tris
            .data
            .chunks_exact(3)
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
            .collect();
        if triangles.iter().flatten().any(|&i| i >= nv) {
            return Err(Error::input(
                dir.join("sfm_triangles.npy").display().to_string(),
                "a triangle index is beyond the vertex count",
            ));
        }
        let lm_path = dir.join("sfm_landmarks.json");
        let text = std::fs::read_to_string(&lm_path).map_err(|e| Error::io(&lm_path, e))?;
        let json: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| Error::input(lm_path.display().to_string(), e.to_string()))?;
        let mut landmarks = Vec::new();
        if let Some(obj) = json["vertex_index"].as_object() {
            for (name, v) in obj {
                let name: LandmarkName = name
                    .parse()
                    .map_err(|e: String| Error::input(lm_path.display().to_string(), e))?;
                let i = v.as_u64().filter(|&i| i < nv as u64).ok_or_else(|| {
                    Error::input(
                        lm_path.display().to_string(),
                        format!("bad vertex index for {name}"),
                    )
                })?;
                landmarks.push((name, i as usize));
            }
        }
        Ok(SurreyModel {
            mean: mean.data,
            basis: basis.data,
            stddev: eig.data.iter().map(|e| e.max(0.0).sqrt()).collect(),
            expressions: expr.data.chunks_exact(n3).map(|c| c.to_vec()).collect(),
            triangles,
            landmarks,
        })
    }

    /// Number of shape components.
    pub fn components(&self) -> usize {
        self.stddev.len()
    }

    /// Number of expression blendshapes.
    pub fn expressions(&self) -> usize {
        self.expressions.len()
    }

    /// The face with shape coefficients `c` (in standard deviations; shorter
    /// than [`components`](Self::components) means the rest are 0) and
    /// expression weights `w` (index, weight), canonical frame, mm.
    pub fn face(&self, c: &[f64], w: &[(usize, f64)]) -> Mesh {
        let k = self.stddev.len();
        let mut v = self.mean.clone();
        for (r, vr) in v.iter_mut().enumerate() {
            let row = &self.basis[r * k..(r + 1) * k];
            for j in 0..c.len().min(k) {
                *vr += row[j] * c[j] * self.stddev[j];
            }
        }
        for &(e, weight) in w {
            if let Some(ex) = self.expressions.get(e) {
                for (vr, d) in v.iter_mut().zip(ex) {
                    *vr += d * weight;
                }
            }
        }
        let f = canonical();
        Mesh::new(
            v.chunks_exact(3)
                .map(|p| f.apply([p[0], p[1], p[2]]))
                .collect(),
            self.triangles.clone(),
        )
    }

    /// The mean face.
    pub fn mean_face(&self) -> Mesh {
        self.face(&[], &[])
    }

    /// A random identity: every coefficient drawn from N(0, 1).
    pub fn random_face(&self, rng: &mut impl Rng) -> Mesh {
        let c: Vec<f64> = (0..self.components())
            .map(|_| rng.sample(StandardNormal))
            .collect();
        self.face(&c, &[])
    }

    /// The model's named landmarks on `face` (a face of this model).
    pub fn landmarks(&self, face: &Mesh) -> Landmarks {
        let mut l = Landmarks::new();
        for (n, i) in &self.landmarks {
            if let Some(p) = face.positions.get(*i) {
                l.insert(*n, *p);
            }
        }
        l
    }
}

/// Settings of a Surrey-model data set ([`write_dataset`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SfmDatasetOptions {
    /// The model's folder (in a recipe: relative to the recipe; required).
    pub model: std::path::PathBuf,
    /// Number of faces.
    pub faces: usize,
    /// About how many vertices each re-scan has.
    pub scan_vertices: usize,
    /// Seed of the whole data set.
    pub seed: u64,
    /// Share of faces given a random expression.
    pub expression_fraction: f64,
    /// Range of the expression weight (1 is the full blendshape).
    pub expression_weight: (f64, f64),
    /// Standard deviation (mm) of the scanner noise along its rays.
    pub noise_mm: f64,
    /// Spikes thrown toward the viewer in each eye of each scan.
    pub spikes_per_eye: usize,
}

impl Default for SfmDatasetOptions {
    fn default() -> Self {
        SfmDatasetOptions {
            model: std::path::PathBuf::new(),
            faces: 150,
            scan_vertices: 30_000,
            seed: 1,
            expression_fraction: 0.3,
            expression_weight: (0.3, 1.0),
            noise_mm: 0.1,
            spikes_per_eye: 6,
        }
    }
}

/// One face of a Surrey-model data set: the model face (dense truth, the
/// model's topology), its re-scan and its landmarks, all canonical, mm.
#[derive(Debug, Clone)]
pub struct SfmFace {
    /// The model face.
    pub truth: Mesh,
    /// The virtual re-scan (new topology and sampling, noise, eye spikes).
    pub scan: Mesh,
    /// The model's landmarks on the face.
    pub landmarks: Landmarks,
    /// The expression (index, weight), if any.
    pub expression: Option<(usize, f64)>,
}

/// Draws a face's shape coefficients (every one from N(0, 1)) and, with
/// probability `fraction`, an expression (a random blendshape at a weight
/// uniform in `weight`), in that order from `rng`.
pub(crate) fn draw_identity(
    model: &SurreyModel,
    rng: &mut impl Rng,
    fraction: f64,
    weight: (f64, f64),
) -> (Vec<f64>, Option<(usize, f64)>) {
    let c: Vec<f64> = (0..model.components())
        .map(|_| rng.sample(StandardNormal))
        .collect();
    let expression = if model.expressions() > 0 && rng.random::<f64>() < fraction {
        let e = rng.random_range(0..model.expressions());
        let (lo, hi) = weight;
        Some((e, lo + (hi - lo) * rng.random::<f64>()))
    } else {
        None
    };
    (c, expression)
}

/// The centres of the two eyes (the midpoints of each eye's corners), where
/// the scanner throws its spikes.
pub(crate) fn eye_centres(landmarks: &Landmarks) -> Vec<[f64; 3]> {
    [
        (
            LandmarkName::ExocanthionRight,
            LandmarkName::EndocanthionRight,
        ),
        (
            LandmarkName::EndocanthionLeft,
            LandmarkName::ExocanthionLeft,
        ),
    ]
    .iter()
    .filter_map(|(a, b)| {
        Some(crate::mesh::scale(
            crate::mesh::add(landmarks.get(*a)?, landmarks.get(*b)?),
            0.5,
        ))
    })
    .collect()
}

/// The scanner settings of a Surrey data set's face: `opts`'s count and
/// noise, spikes within 5 mm of the given centres, seeded `seed`.
pub(crate) fn scan_options(
    opts: &SfmDatasetOptions,
    seed: u64,
    spike_centres: Vec<[f64; 3]>,
) -> super::scanner::ScanOptions {
    super::scanner::ScanOptions {
        target_vertices: opts.scan_vertices,
        seed,
        noise_sigma: opts.noise_mm,
        spike_centres,
        spikes_per_centre: opts.spikes_per_eye,
        spike_radius: 5.0,
        ..Default::default()
    }
}

/// The seed stream of a Surrey data set's identities (see
/// [`identity_seed`]).
pub const IDENTITY_STREAM: u64 = 11;

/// The seed that draws identity `k` of a Surrey data set with seed `seed`.
pub fn identity_seed(seed: u64, k: usize) -> u64 {
    super::face_seed(seed, k, IDENTITY_STREAM)
}

/// The shape coefficients and expression of face `k` of the data set
/// `opts`, as [`dataset_face`] draws them (without scanning).
pub fn dataset_identity(
    model: &SurreyModel,
    k: usize,
    opts: &SfmDatasetOptions,
) -> (Vec<f64>, Option<(usize, f64)>) {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(identity_seed(opts.seed, k));
    draw_identity(
        model,
        &mut rng,
        opts.expression_fraction,
        opts.expression_weight,
    )
}

/// Face `k` of the data set `opts` (deterministic in `opts.seed` and `k`).
pub fn dataset_face(model: &SurreyModel, k: usize, opts: &SfmDatasetOptions) -> Result<SfmFace> {
    let (c, expression) = dataset_identity(model, k, opts);
    let truth = model.face(&c, expression.as_slice());
    let landmarks = model.landmarks(&truth);
    let eyes = eye_centres(&landmarks);
    let scan = super::scanner::scan(
        &truth,
        &scan_options(opts, super::face_seed(opts.seed, k, 12), eyes),
    )?
    .mesh;
    Ok(SfmFace {
        truth,
        scan,
        landmarks,
        expression,
    })
}

/// The name of face `k`: `sfm_000` and so on.
pub fn face_name(k: usize) -> String {
    format!("sfm_{k:03}")
}

/// Writes a Surrey-model data set to `dir` (created if missing):
/// `reference.off` (the model's mean face) with `reference.landmarks.json`,
/// then per face the re-scan `sfm_000.off`, its landmarks
/// `sfm_000.landmarks.json` (the model's 12 names) and its dense truth
/// `sfm_000.truth.off` (the model face, in the reference's topology).
/// Canonical frame, mm; the bytes do not depend on the thread count.
pub fn write_dataset(model: &SurreyModel, dir: &Path, opts: &SfmDatasetOptions) -> Result<usize> {
    use rayon::prelude::*;
    if opts.faces == 0
        || opts.scan_vertices < 500
        || !(0.0..=1.0).contains(&opts.expression_fraction)
    {
        return Err(Error::setting(
            "input.sfm",
            "faces >= 1, scan_vertices >= 500 and expression_fraction in [0, 1]",
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mean = model.mean_face();
    crate::io::write_mesh(&dir.join("reference.off"), &mean)?;
    crate::io::landmarks::write(
        &dir.join("reference.landmarks.json"),
        crate::frame::Units::Mm,
        &model.landmarks(&mean),
    )?;
    (0..opts.faces)
        .into_par_iter()
        .map(|k| {
            let f = dataset_face(model, k, opts)?;
            let name = face_name(k);
            crate::io::write_mesh(&dir.join(format!("{name}.off")), &f.scan)?;
            crate::io::landmarks::write(
                &dir.join(format!("{name}.landmarks.json")),
                crate::frame::Units::Mm,
                &f.landmarks,
            )?;
            crate::io::write_mesh(&dir.join(format!("{name}.truth.off")), &f.truth)
        })
        .collect::<Result<Vec<()>>>()?;
    Ok(opts.faces)
}

/// The model's frame (+y up, +z front, mm) to the canonical one.
fn canonical() -> FrameTransform {
    FrameTransform {
        rows: [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
        mm_per_unit: 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn model() -> SurreyModel {
        let d = std::env::var_os("FACECORPUS_SAMPLES")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
            .join("sfm");
        SurreyModel::load(&d)
            .unwrap_or_else(|e| panic!("the Surrey Face Model is needed at {}: {e}", d.display()))
    }

    #[test]
    fn the_model_loads_and_makes_sane_faces() {
        let m = model();
        assert_eq!(m.components(), 63);
        let mean = m.mean_face();
        assert_eq!(mean.n_vertices(), 3448);
        let lm = m.landmarks(&mean);
        assert_eq!(lm.len(), 12);
        // Canonical frame: the nose tip is the most frontal landmark, the
        // subject's right eye corner has x > 0, the nasion is above the mouth.
        let tip = lm.get(LandmarkName::Pronasal).unwrap();
        assert!(lm.0.values().all(|p| p[1] <= tip[1] + 1e-9));
        assert!(lm.get(LandmarkName::ExocanthionRight).unwrap()[0] > 0.0);
        assert!(
            lm.get(LandmarkName::Nasion).unwrap()[2]
                > lm.get(LandmarkName::CheilionLeft).unwrap()[2]
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let a = m.random_face(&mut rng);
        let b = m.random_face(&mut rng);
        assert_ne!(a.positions, b.positions);
        assert_eq!(a.triangles, mean.triangles);
        // One standard deviation of the first component moves the face by millimetres.
        let d = crate::mesh::dist(m.face(&[1.0], &[]).positions[0], mean.positions[0]);
        assert!(d > 0.01 && d < 50.0, "{d}");
    }

    #[test]
    fn the_model_frame_is_the_recipe_rotation() {
        let f = FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap();
        assert_eq!(canonical(), f);
    }
}
