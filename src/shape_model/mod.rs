//! The shape model: a principal-component (PCA) model of the registered
//! faces, what a dense-correspondence corpus is built for (issue 17).
//!
//! Every registered face has the reference's vertices in the same order,
//! so a face is one point in a space of `3 V` coordinates. The faces are
//! first brought into one frame by generalised Procrustes analysis
//! ([`procrustes`]: rigid by default, so the model keeps the faces' sizes
//! in millimetres, or by similarity), then the mean and the principal
//! directions of their spread are computed from the `n x n` Gram matrix of
//! the centred faces (`n` faces are far fewer than `3 V` coordinates), as
//! every 3D morphable model since Blanz and Vetter 1999 does. The model
//! is `x = mean + sum_i b_i u_i` with orthonormal components `u_i` and
//! independent coefficients `b_i` of variance `variances[i]` (mm²).
//!
//! Its quality, as the literature reports it (Styner et al. 2003), is in
//! [`quality`]. Which faces go in (the train split), which vertices (the
//! face regions by default) and the files it is written to are the
//! corpus's business ([`crate::corpus::shape`]). Everything here is
//! sequential or an ordered parallel map, so the same faces give the same
//! bits on any thread count.

pub mod file;
pub mod quality;

use crate::error::{Error, Result};
use crate::geometry::tps::{self, Alignment};
use crate::mesh;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Which reference vertices the model describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VertexSet {
    /// The vertices of the face regions (every region of
    /// [`crate::corpus::regions`] but `other`: not the back of the head,
    /// the neck or the ears, which no frontal scan sees and the
    /// registration only extrapolates); all vertices when the reference
    /// has no regions.
    Face,
    /// Every vertex of the reference.
    All,
}

/// `[model]`: the corpus's shape model (schemas/recipe.md).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelParams {
    /// Build the model (default true; it needs [`MIN_FACES`] registered
    /// train faces).
    pub enabled: bool,
    /// The vertices modelled: `face` (default) or `all`.
    pub vertices: VertexSet,
    /// The Procrustes alignment: `rigid` (default: sizes stay in the
    /// model) or `similarity` (shape only).
    pub alignment: Alignment,
    /// At most this many components are kept (at most one fewer than the
    /// train faces exist).
    pub max_components: usize,
    /// Random model instances drawn for the specificity (0: none).
    pub specificity_samples: usize,
    /// Seed of those instances.
    pub seed: u64,
}

impl Default for ModelParams {
    fn default() -> Self {
        ModelParams {
            enabled: true,
            vertices: VertexSet::Face,
            alignment: Alignment::Rigid,
            max_components: 200,
            specificity_samples: 100,
            seed: 1,
        }
    }
}

impl ModelParams {
    /// Checks the counts against [`crate::limits`].
    pub fn validate(&self) -> crate::Result<()> {
        use crate::limits::{count, MODEL_COMPONENTS, MODEL_SAMPLES};
        count(
            "model.max_components",
            self.max_components as u64,
            1,
            MODEL_COMPONENTS,
        )?;
        count(
            "model.specificity_samples",
            self.specificity_samples as u64,
            0,
            MODEL_SAMPLES,
        )
    }
}

/// The fewest train faces a model is built from (two faces give one
/// direction and nothing to check it with).
pub const MIN_FACES: usize = 3;

/// Procrustes rounds at most; each brings every face onto the current
/// mean; it stops earlier once no face moves by more than the tolerance.
const PROCRUSTES_ROUNDS: usize = 30;

/// Procrustes stops when no face moved more than this (mm, mean per vertex).
const PROCRUSTES_TOLERANCE_MM: f64 = 1e-6;

/// A component is kept while its eigenvalue exceeds this share of the
/// largest: below it is rounding (the centred faces span at most `n - 1`
/// directions).
const RANK_TOLERANCE: f64 = 1e-10;

/// ... and while its variance per coordinate exceeds this (mm², a spread
/// of a micrometre): faces that differ by less differ by rounding and the
/// Procrustes tolerance only.
const MIN_COORDINATE_VARIANCE: f64 = 1e-12;

/// A PCA shape model over `V` vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeModel {
    /// The mean face, `V` points (mm, in the frame of the Procrustes anchor).
    pub mean: Vec<[f64; 3]>,
    /// `K` orthonormal components (each `V` points; as `3 V` vectors they
    /// have unit length and are mutually orthogonal), by decreasing
    /// variance. Each one's largest coordinate in magnitude is positive.
    pub components: Vec<Vec<[f64; 3]>>,
    /// The variance of each component's coefficient (mm²).
    pub variances: Vec<f64>,
    /// The faces' total variance (mm², the sum over every direction, also
    /// those not kept).
    pub total_variance: f64,
    /// How faces are aligned onto the mean.
    pub alignment: Alignment,
}

/// The inner product of two point lists read as
/// `3 V` vectors.
pub fn dot(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    a.iter().zip(b).map(|(p, q)| mesh::dot(*p, *q)).sum()
}

/// The mean distance between corresponding points (mm).
pub fn mean_distance(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    a.iter()
        .zip(b)
        .map(|(p, q)| mesh::dist(*p, *q))
        .sum::<f64>()
        / a.len() as f64
}

fn mean_of(shapes: &[Vec<[f64; 3]>]) -> Vec<[f64; 3]> {
    let nv = shapes[0].len();
    let mut m = vec![[0.0; 3]; nv];
    for s in shapes {
        for (a, p) in m.iter_mut().zip(s) {
            *a = mesh::add(*a, *p);
        }
    }
    let k = 1.0 / shapes.len() as f64;
    m.iter().map(|p| mesh::scale(*p, k)).collect()
}

fn moved(shape: &[[f64; 3]], t: &([[f64; 3]; 3], [f64; 3])) -> Vec<[f64; 3]> {
    shape.iter().map(|p| tps::apply_linear(t, *p)).collect()
}

/// Generalised Procrustes analysis: `shapes` (each the same `V` points in
/// the same order) aligned onto their common mean by `how`, the mean
/// itself held in `anchor`'s frame (aligned onto it by `how` every
/// round), until no face moves by more than 10⁻⁶ mm. Fails on fewer than
/// 3 points or a non-finite coordinate.
pub fn procrustes(
    shapes: &[Vec<[f64; 3]>],
    anchor: &[[f64; 3]],
    how: Alignment,
) -> Result<Vec<Vec<[f64; 3]>>> {
    if shapes.is_empty() {
        return Ok(Vec::new());
    }
    let mut cur: Vec<Vec<[f64; 3]>> = shapes
        .iter()
        .map(|s| Ok(moved(s, &tps::align(s, anchor, how)?)))
        .collect::<Result<_>>()?;
    for _ in 0..PROCRUSTES_ROUNDS {
        let m = mean_of(&cur);
        let mean = moved(&m, &tps::align(&m, anchor, how)?);
        let next: Vec<Vec<[f64; 3]>> = cur
            .par_iter()
            .map(|s| Ok(moved(s, &tps::align(s, &mean, how)?)))
            .collect::<Result<_>>()?;
        let shift = next
            .iter()
            .zip(&cur)
            .map(|(a, b)| mean_distance(a, b))
            .fold(0.0, f64::max);
        cur = next;
        if shift < PROCRUSTES_TOLERANCE_MM {
            break;
        }
    }
    Ok(cur)
}

/// A model and the training faces as aligned for it.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The model.
    pub model: ShapeModel,
    /// The training faces after the Procrustes alignment, in input order.
    pub aligned: Vec<Vec<[f64; 3]>>,
}

/// Builds the model of `shapes` (at least [`MIN_FACES`], each the same
/// `V` points): Procrustes onto `anchor`'s frame by `how`, then PCA,
/// keeping at most `max_components` components.
pub fn fit(
    shapes: &[Vec<[f64; 3]>],
    anchor: &[[f64; 3]],
    how: Alignment,
    max_components: usize,
) -> Result<Fit> {
    let n = shapes.len();
    if n < MIN_FACES {
        return Err(Error::input(
            "shape model",
            format!("{n} faces; a model needs at least {MIN_FACES}"),
        ));
    }
    let nv = anchor.len();
    if let Some(bad) = shapes.iter().position(|s| s.len() != nv) {
        return Err(Error::input(
            "shape model",
            format!(
                "face {bad} has {} points, the anchor {nv}",
                shapes[bad].len()
            ),
        ));
    }
    let aligned = procrustes(shapes, anchor, how)?;
    let mean = mean_of(&aligned);
    let centred: Vec<Vec<[f64; 3]>> = aligned
        .iter()
        .map(|s| {
            s.iter()
                .zip(&mean)
                .map(|(p, m)| mesh::sub(*p, *m))
                .collect()
        })
        .collect();
    // The Gram matrix, each entry one dot product in vertex order.
    let rows: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|i| (i..n).map(|j| dot(&centred[i], &centred[j])).collect())
        .collect();
    let gram = nalgebra::DMatrix::from_fn(n, n, |i, j| {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        rows[a][b - a]
    });
    let eig = gram.symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        eig.eigenvalues[b]
            .total_cmp(&eig.eigenvalues[a])
            .then(a.cmp(&b))
    });
    let top = eig.eigenvalues[order[0]].max(0.0);
    let dof = (n - 1) as f64;
    let total_variance = eig.eigenvalues.iter().map(|l| l.max(0.0)).sum::<f64>() / dof;
    let kept: Vec<usize> = order
        .into_iter()
        .filter(|&k| {
            let l = eig.eigenvalues[k];
            l > RANK_TOLERANCE * top && l / dof > MIN_COORDINATE_VARIANCE * (3 * nv) as f64
        })
        .take(max_components.min(n - 1))
        .collect();
    let components: Vec<Vec<[f64; 3]>> = kept
        .par_iter()
        .map(|&k| {
            let v = eig.eigenvectors.column(k);
            let mut u = vec![[0.0; 3]; nv];
            for (i, c) in centred.iter().enumerate() {
                for (a, p) in u.iter_mut().zip(c) {
                    *a = mesh::add(*a, mesh::scale(*p, v[i]));
                }
            }
            let len = dot(&u, &u).sqrt();
            // The sign: the largest coordinate in magnitude is positive
            // (the first of equals), so the model does not depend on
            // the eigensolver's choice.
            let mut big = 0.0f64;
            for c in u.iter().flatten() {
                if c.abs() > big.abs() {
                    big = *c;
                }
            }
            let s = if big < 0.0 { -1.0 / len } else { 1.0 / len };
            u.iter().map(|p| mesh::scale(*p, s)).collect()
        })
        .collect();
    let variances = kept.iter().map(|&k| eig.eigenvalues[k] / dof).collect();
    Ok(Fit {
        model: ShapeModel {
            mean,
            components,
            variances,
            total_variance,
            alignment: how,
        },
        aligned,
    })
}

impl ShapeModel {
    /// Vertices `V`.
    pub fn n_vertices(&self) -> usize {
        self.mean.len()
    }

    /// Components `K`.
    pub fn n_components(&self) -> usize {
        self.components.len()
    }

    /// The share of the total variance the first `k` components explain.
    pub fn explained(&self, k: usize) -> f64 {
        if self.total_variance <= 0.0 {
            return 1.0;
        }
        // (+ 0.0: an empty sum is -0.0.)
        (self.variances.iter().take(k).sum::<f64>() + 0.0) / self.total_variance
    }

    /// The fewest components that explain `share` of the variance, if the
    /// kept ones do.
    pub fn components_for(&self, share: f64) -> Option<usize> {
        (0..=self.n_components()).find(|&k| self.explained(k) >= share - 1e-12)
    }

    /// `shape` (the model's `V` points) aligned onto the mean by the
    /// model's alignment.
    pub fn align(&self, shape: &[[f64; 3]]) -> Result<Vec<[f64; 3]>> {
        Ok(moved(
            shape,
            &tps::align(shape, &self.mean, self.alignment)?,
        ))
    }

    /// The coefficients of an aligned shape: its projection on every
    /// component (mm).
    pub fn project(&self, aligned: &[[f64; 3]]) -> Vec<f64> {
        let mut r: Vec<[f64; 3]> = aligned
            .iter()
            .zip(&self.mean)
            .map(|(p, m)| mesh::sub(*p, *m))
            .collect();
        // One component at a time, from the residual (the projection
        // stays exact when the components are orthogonal only to rounding).
        self.components
            .iter()
            .map(|u| {
                let c = dot(u, &r);
                for (a, q) in r.iter_mut().zip(u) {
                    *a = mesh::sub(*a, mesh::scale(*q, c));
                }
                c
            })
            .collect()
    }

    /// The reconstruction error of an aligned shape with `k = 0, 1, ..., K`
    /// components: the mean distance (mm) between its vertices and those of
    /// its projection on the first `k` components (`k = 0`: the mean).
    pub fn errors(&self, aligned: &[[f64; 3]]) -> Vec<f64> {
        let mut r: Vec<[f64; 3]> = aligned
            .iter()
            .zip(&self.mean)
            .map(|(p, m)| mesh::sub(*p, *m))
            .collect();
        let norm =
            |r: &[[f64; 3]]| r.iter().map(|p| mesh::norm(*p)).sum::<f64>() / r.len().max(1) as f64;
        let mut out = Vec::with_capacity(self.n_components() + 1);
        out.push(norm(&r));
        for u in &self.components {
            let c = dot(u, &r);
            for (a, q) in r.iter_mut().zip(u) {
                *a = mesh::sub(*a, mesh::scale(*q, c));
            }
            out.push(norm(&r));
        }
        out
    }

    /// The face `mean + sum_i b_i u_i` of coefficients `b` (mm; fewer than
    /// `K` leave the rest at 0).
    pub fn instance(&self, b: &[f64]) -> Vec<[f64; 3]> {
        let mut x = self.mean.clone();
        for (u, &c) in self.components.iter().zip(b) {
            for (a, q) in x.iter_mut().zip(u) {
                *a = mesh::add(*a, mesh::scale(*q, c));
            }
        }
        x
    }
}

/// Point sets with known answers for the tests.
#[cfg(test)]
pub(crate) mod testdata {
    /// About `nv` points (a multiple of 8), closed under mirroring in each
    /// coordinate plane: centred, with a diagonal covariance of three
    /// different variances.
    pub fn symmetric_base(nv: usize) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for i in 0..nv.div_ceil(8) {
            let t = i as f64 + 1.0;
            let p = [
                60.0 * (0.37 * t).sin().abs() + 1.0,
                40.0 * (0.71 * t).cos().abs() + 1.0,
                20.0 * (0.13 * t).sin().abs() + 1.0,
            ];
            for s in 0..8 {
                let sg = |b: usize| if s & b == 0 { 1.0 } else { -1.0 };
                out.push([sg(1) * p[0], sg(2) * p[1], sg(4) * p[2]]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` faces of a known linear model: a base of points symmetric
    /// under the three mirror planes (centred, diagonal covariance) plus
    /// two modes that stretch it along axes (`diag(1, -1, 0)` and
    /// `diag(0, 0, 1)` applied to the base), so that no rotation or
    /// translation can take any of a face's shape away: the rigid
    /// Procrustes alignment of such faces onto each other is the
    /// identity, and the model is known exactly.
    fn linear_faces(n: usize, nv: usize) -> (Vec<Vec<[f64; 3]>>, Vec<[f64; 3]>) {
        let base = testdata::symmetric_base(nv);
        let m1: Vec<[f64; 3]> = base.iter().map(|p| [p[0], -p[1], 0.0]).collect();
        let m2: Vec<[f64; 3]> = base.iter().map(|p| [0.0, 0.0, p[2]]).collect();
        let faces = (0..n)
            .map(|f| {
                let a = 0.04 * ((f % 4) as f64 - 1.5);
                let b = if f % 3 == 0 { 0.01 } else { -0.005 };
                base.iter()
                    .zip(m1.iter().zip(&m2))
                    .map(|(p, (u, v))| {
                        mesh::add(*p, mesh::add(mesh::scale(*u, a), mesh::scale(*v, b)))
                    })
                    .collect()
            })
            .collect();
        (faces, base)
    }

    fn turned(s: &[[f64; 3]], deg: f64, shift: [f64; 3]) -> Vec<[f64; 3]> {
        let (sn, cs) = deg.to_radians().sin_cos();
        s.iter()
            .map(|p| mesh::add([cs * p[0] - sn * p[2], p[1], sn * p[0] + cs * p[2]], shift))
            .collect()
    }

    #[test]
    fn copies_of_one_face_in_other_poses_have_no_variance() {
        let (faces, base) = linear_faces(1, 60);
        let shapes: Vec<Vec<[f64; 3]>> = (0..5)
            .map(|i| turned(&faces[0], 7.0 * i as f64, [i as f64, -2.0 * i as f64, 3.0]))
            .collect();
        let f = fit(&shapes, &base, Alignment::Rigid, 10).unwrap();
        assert!(f.model.total_variance < 1e-12, "{}", f.model.total_variance);
        assert_eq!(f.model.n_components(), 0);
        for a in &f.aligned {
            assert!(mean_distance(a, &f.model.mean) < 1e-9);
        }
    }

    #[test]
    fn a_two_mode_model_is_recovered_exactly_whatever_the_pose() {
        let (faces, base) = linear_faces(12, 80);
        let posed: Vec<Vec<[f64; 3]>> = faces
            .iter()
            .enumerate()
            .map(|(i, f)| turned(f, 3.0 * i as f64 - 15.0, [2.0 * i as f64, 0.0, -1.0]))
            .collect();
        let f = fit(&posed, &base, Alignment::Rigid, 10).unwrap();
        let m = &f.model;
        // Two directions, and nothing else.
        assert_eq!(m.n_components(), 2);
        assert!((m.explained(2) - 1.0).abs() < 1e-9, "{}", m.explained(2));
        assert_eq!(m.components_for(0.5), Some(1));
        assert_eq!(m.components_for(1.0 - 1e-9), Some(2));
        // Orthonormal.
        for (i, u) in m.components.iter().enumerate() {
            for (j, v) in m.components.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot(u, v) - want).abs() < 1e-9, "{i} {j}");
            }
        }
        // Every training face is rebuilt by two components.
        for a in &f.aligned {
            let e = m.errors(a);
            assert_eq!(e.len(), m.n_components() + 1);
            assert!(e[2] < 1e-9, "{e:?}");
            assert!(e.windows(2).all(|w| w[1] <= w[0] + 1e-12), "{e:?}");
            // The instance of the coefficients is the face.
            let b = m.project(a);
            assert!(mean_distance(&m.instance(&b), a) < 1e-9);
        }
        // The variances: the coefficients' sample variances.
        let var = |xs: &[f64]| {
            let mu = xs.iter().sum::<f64>() / xs.len() as f64;
            xs.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (xs.len() - 1) as f64
        };
        let coeffs: Vec<Vec<f64>> = f.aligned.iter().map(|a| m.project(a)).collect();
        for k in 0..2 {
            let c: Vec<f64> = coeffs.iter().map(|c| c[k]).collect();
            assert!((var(&c) - m.variances[k]).abs() < 1e-9 * m.variances[k]);
        }
        assert!(m.variances[0] > m.variances[1]);
    }

    #[test]
    fn the_model_is_the_same_bits_for_shuffled_poses_and_any_thread_count() {
        let (faces, base) = linear_faces(9, 50);
        let a = fit(&faces, &base, Alignment::Rigid, 5).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| fit(&faces, &base, Alignment::Rigid, 5).unwrap());
        assert_eq!(a.model, b.model);
        // A face turned before the fit gives the same model (to rounding).
        let mut moved_faces = faces.clone();
        moved_faces[3] = turned(&faces[3], 25.0, [5.0, 5.0, 5.0]);
        let c = fit(&moved_faces, &base, Alignment::Rigid, 5).unwrap();
        for (x, y) in a.model.variances.iter().zip(&c.model.variances) {
            assert!((x - y).abs() < 1e-8 * x.max(1.0), "{x} {y}");
        }
    }

    #[test]
    fn similarity_alignment_removes_size_and_rigid_keeps_it() {
        let (faces, base) = linear_faces(1, 40);
        let shapes: Vec<Vec<[f64; 3]>> = [1.0, 1.1, 0.9, 1.2]
            .iter()
            .map(|s| faces[0].iter().map(|p| mesh::scale(*p, *s)).collect())
            .collect();
        let sim = fit(&shapes, &base, Alignment::Similarity, 5).unwrap();
        assert!(
            sim.model.total_variance < 1e-9,
            "{}",
            sim.model.total_variance
        );
        let rigid = fit(&shapes, &base, Alignment::Rigid, 5).unwrap();
        assert_eq!(rigid.model.n_components(), 1);
        assert!(rigid.model.explained(1) > 0.999_999);
    }

    #[test]
    fn too_few_faces_or_mismatched_faces_are_refused() {
        let (faces, base) = linear_faces(3, 20);
        let e = fit(&faces[..2], &base, Alignment::Rigid, 5).unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        let mut bad = faces.clone();
        bad[1].pop();
        let e = fit(&bad, &base, Alignment::Rigid, 5).unwrap_err();
        assert!(
            e.to_string()
                .contains("face 1 has 23 points, the anchor 24"),
            "{e}"
        );
    }

    #[test]
    fn the_model_keys_read_from_a_recipe_and_are_bounded() {
        let p: ModelParams =
            toml::from_str("alignment = \"similarity\"\nvertices = \"all\"").unwrap();
        assert_eq!(p.alignment, Alignment::Similarity);
        assert_eq!(p.vertices, VertexSet::All);
        assert!(p.enabled);
        assert!(toml::from_str::<ModelParams>("component = 3").is_err());
        let p = ModelParams {
            max_components: 0,
            ..ModelParams::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("model.max_components"));
    }
}
