//! The shape model's quality, the three measures of Styner et al. (2003)
//! that the 3D morphable-model literature reports (LSFM, BFM 2017), each
//! against the number of components `k`:
//!
//! - **compactness**: the share of the variance the first `k` components
//!   explain ([`super::ShapeModel::explained`]);
//! - **generalisation**: how well the model describes faces it was not
//!   built from: each held-out face aligned onto the mean and projected on
//!   the first `k` components, the mean distance (mm) between its vertices
//!   and its projection's, averaged over the faces ([`generalisation`]).
//!   The held-out faces are the test split's; a corpus without one is
//!   cross-validated over its train faces ([`cross_validated`]);
//! - **specificity**: how face-like the model's own faces are: random
//!   instances (coefficients drawn from the model's Gaussian), each one's
//!   mean vertex distance to the nearest training face, averaged over the
//!   instances ([`specificity`]).
//!
//! Lower is better for the last two; both are in millimetres.

use super::{fit, Fit, ShapeModel, MIN_FACES};
use crate::error::Result;
use crate::geometry::tps::Alignment;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Folds of the cross-validation when a corpus has no test faces.
pub const FOLDS: usize = 5;

/// The component counts the specificity is measured at (each needs every
/// instance compared with every train face); the model's own count is
/// added.
pub const SPECIFICITY_AT: [usize; 22] = [
    0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30, 40, 50, 60, 80, 100, 150, 200, 300,
];

/// The mean and the sample standard deviation of `v` (0 for one value).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// Per held-out face, its reconstruction error (mm) with `k = 0 ..= K`
/// components, after aligning it onto the model's mean.
pub fn generalisation(model: &ShapeModel, held_out: &[Vec<[f64; 3]>]) -> Result<Vec<Vec<f64>>> {
    held_out
        .par_iter()
        .map(|s| Ok(model.errors(&model.align(s)?)))
        .collect()
}

/// Generalisation by `folds`-fold cross-validation over `shapes` (face
/// `i` is held out in fold `i mod folds`; every fold's model is built
/// like the corpus's): per face its errors with `k = 0 ..= K_min`
/// components, `K_min` the smallest fold model's count. `None` when a
/// fold would keep fewer than [`MIN_FACES`] faces.
pub fn cross_validated(
    shapes: &[Vec<[f64; 3]>],
    anchor: &[[f64; 3]],
    how: Alignment,
    max_components: usize,
    folds: usize,
) -> Result<Option<Vec<Vec<f64>>>> {
    let n = shapes.len();
    if folds < 2 || n < folds || n - n.div_ceil(folds) < MIN_FACES {
        return Ok(None);
    }
    let mut per_face: Vec<Option<Vec<f64>>> = vec![None; n];
    for f in 0..folds {
        let train: Vec<Vec<[f64; 3]>> = (0..n)
            .filter(|i| i % folds != f)
            .map(|i| shapes[i].clone())
            .collect();
        let Fit { model, .. } = fit(&train, anchor, how, max_components)?;
        let held: Vec<usize> = (0..n).filter(|i| i % folds == f).collect();
        let shapes_out: Vec<Vec<[f64; 3]>> = held.iter().map(|&i| shapes[i].clone()).collect();
        for (i, e) in held.into_iter().zip(generalisation(&model, &shapes_out)?) {
            per_face[i] = Some(e);
        }
    }
    let per_face: Vec<Vec<f64>> = per_face.into_iter().flatten().collect();
    let k = per_face.iter().map(Vec::len).min().unwrap_or(0);
    Ok(Some(
        per_face.into_iter().map(|e| e[..k].to_vec()).collect(),
    ))
}

/// The specificity at each `k` of `at` (at most the model's count): for
/// `samples` instances with coefficients `b_i = z_i sqrt(variance_i)`,
/// `z` standard normal from a ChaCha8 stream seeded `seed` (the same
/// draws at every `k`), the mean vertex distance (mm) to the nearest of
/// `training` (aligned as for the model). Returns `(k, mean, std)`.
pub fn specificity(
    model: &ShapeModel,
    training: &[Vec<[f64; 3]>],
    samples: usize,
    seed: u64,
    at: &[usize],
) -> Vec<(usize, f64, f64)> {
    let kmax = model.n_components();
    let mut ks: Vec<usize> = at.iter().copied().filter(|&k| k <= kmax).collect();
    ks.push(kmax);
    ks.sort_unstable();
    ks.dedup();
    if samples == 0 || training.is_empty() {
        return Vec::new();
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let z: Vec<Vec<f64>> = (0..samples)
        .map(|_| (0..kmax).map(|_| StandardNormal.sample(&mut rng)).collect())
        .collect();
    // Per instance, the nearest distance at each k (built up one
    // component at a time).
    let nearest: Vec<Vec<f64>> = z
        .par_iter()
        .map(|z| {
            let mut x = model.mean.clone();
            let mut done = 0;
            let mut best = 0;
            ks.iter()
                .map(|&k| {
                    let new = z[done..k]
                        .iter()
                        .zip(&model.variances[done..k])
                        .zip(&model.components[done..k]);
                    for ((zi, var), u) in new {
                        let c = zi * var.sqrt();
                        for (a, q) in x.iter_mut().zip(u) {
                            *a = crate::mesh::add(*a, crate::mesh::scale(*q, c));
                        }
                    }
                    done = k;
                    nearest_mean_distance(&x, training, &mut best)
                })
                .collect()
        })
        .collect();
    ks.iter()
        .enumerate()
        .map(|(j, &k)| {
            let v: Vec<f64> = nearest.iter().map(|n| n[j]).collect();
            let (m, s) = mean_std(&v);
            (k, m, s)
        })
        .collect()
}

/// The least [`mean_distance`] from `x` to a face of `training` (the same
/// value, to the bit, as the minimum over every face), found faster: the
/// face at `*first` is measured first, and every other face is dropped as
/// soon as its running sum of distances exceeds the best whole sum (the
/// distances are not negative, so the sum only grows). `*first` becomes
/// the nearest face (the next, slightly different instance starts there).
fn nearest_mean_distance(x: &[[f64; 3]], training: &[Vec<[f64; 3]>], first: &mut usize) -> f64 {
    if x.is_empty() || training.is_empty() {
        return if training.is_empty() {
            f64::INFINITY
        } else {
            0.0
        };
    }
    let start = (*first).min(training.len() - 1);
    let order = std::iter::once(start).chain((0..training.len()).filter(move |&t| t != start));
    let mut best_sum = f64::INFINITY;
    for t in order {
        let face = &training[t];
        // The same additions in the same order as mean_distance's sum.
        let mut sum = 0.0f64;
        let mut dropped = false;
        for (block_x, block_t) in x.chunks(256).zip(face.chunks(256)) {
            for (p, q) in block_x.iter().zip(block_t) {
                sum += crate::mesh::dist(*p, *q);
            }
            if sum > best_sum {
                dropped = true;
                break;
            }
        }
        if !dropped && sum < best_sum {
            best_sum = sum;
            *first = t;
        }
    }
    best_sum / x.len() as f64
}

/// How the generalisation was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralisationMethod {
    /// `test split`, `5-fold cross-validation over the train split`, or
    /// `none` (too few faces for either).
    pub method: String,
    /// The faces it was measured on.
    pub faces: Vec<String>,
}

/// One row of the quality table, `k` components.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `k`.
    pub components: usize,
    /// The variance of component `k` (mm²; none for `k = 0`).
    pub variance_mm2: Option<f64>,
    /// The share of the variance the first `k` explain (compactness).
    pub explained: f64,
    /// Generalisation, mean over the held-out faces (mm).
    pub generalisation_mean_mm: Option<f64>,
    /// Its standard deviation over the faces (mm).
    pub generalisation_std_mm: Option<f64>,
    /// Specificity, mean over the instances (mm), where measured.
    pub specificity_mean_mm: Option<f64>,
    /// Its standard deviation over the instances (mm).
    pub specificity_std_mm: Option<f64>,
}

/// The rows `k = 0 ..= K` from the model, the held-out errors per face and
/// the specificity points.
pub fn rows(
    model: &ShapeModel,
    generalisation: &[Vec<f64>],
    specificity: &[(usize, f64, f64)],
) -> Vec<Row> {
    (0..=model.n_components())
        .map(|k| {
            let g: Vec<f64> = generalisation
                .iter()
                .filter_map(|e| e.get(k).copied())
                .collect();
            let (gm, gs) = if g.is_empty() || g.len() < generalisation.len() {
                (None, None)
            } else {
                let (m, s) = mean_std(&g);
                (Some(m), Some(s))
            };
            let sp = specificity.iter().find(|(j, _, _)| *j == k);
            Row {
                components: k,
                variance_mm2: k.checked_sub(1).map(|i| model.variances[i]),
                explained: model.explained(k),
                generalisation_mean_mm: gm,
                generalisation_std_mm: gs,
                specificity_mean_mm: sp.map(|s| s.1),
                specificity_std_mm: sp.map(|s| s.2),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh;
    use crate::shape_model::mean_distance;

    #[test]
    fn the_pruned_nearest_distance_is_the_brute_force_minimum_to_the_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut point = || -> [f64; 3] {
            [
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            ]
        };
        // 1,000 vertices (several blocks of 256), 12 faces, 20 instances.
        let faces: Vec<Vec<[f64; 3]>> = (0..12)
            .map(|_| (0..1000).map(|_| point()).collect())
            .collect();
        let mut first = 5;
        for _ in 0..20 {
            let x: Vec<[f64; 3]> = (0..1000).map(|_| point()).collect();
            let brute = faces
                .iter()
                .map(|t| mean_distance(&x, t))
                .fold(f64::INFINITY, f64::min);
            let before = first;
            let fast = nearest_mean_distance(&x, &faces, &mut first);
            assert_eq!(fast.to_bits(), brute.to_bits(), "started at {before}");
            assert_eq!(mean_distance(&x, &faces[first]).to_bits(), brute.to_bits());
        }
        assert_eq!(nearest_mean_distance(&[], &faces, &mut first), 0.0);
    }

    /// Faces `base + a_f * mode`, the mode a stretch along z that no
    /// rigid motion takes away ([`super::super::testdata`]): a model of
    /// exactly one component.
    fn one_mode(n: usize, nv: usize) -> (Vec<Vec<[f64; 3]>>, Vec<[f64; 3]>) {
        let base = super::super::testdata::symmetric_base(nv);
        let faces = (0..n)
            .map(|f| {
                let a = (f as f64 - (n - 1) as f64 / 2.0) * 0.02;
                base.iter()
                    .map(|p| mesh::add(*p, [0.0, 0.0, a * p[2]]))
                    .collect()
            })
            .collect();
        (faces, base)
    }

    fn stretched(base: &[[f64; 3]], a: f64) -> Vec<[f64; 3]> {
        base.iter()
            .map(|p| mesh::add(*p, [0.0, 0.0, a * p[2]]))
            .collect()
    }

    #[test]
    fn a_face_of_the_model_generalises_exactly_and_a_foreign_one_does_not() {
        let (faces, base) = one_mode(8, 70);
        let f = fit(&faces, &base, Alignment::Rigid, 10).unwrap();
        assert!(f.model.explained(1) > 0.999);
        assert_eq!(f.model.n_components(), 1);
        // A new face on the mode, beyond the training range, turned and moved.
        let new: Vec<[f64; 3]> = stretched(&base, 0.11)
            .iter()
            .map(|p| mesh::add([p[1], -p[0], p[2]], [3.0, 2.0, 1.0]))
            .collect();
        let g = generalisation(&f.model, &[new]).unwrap();
        assert!(g[0][0] > 0.5, "{:?}", g[0]);
        assert!(g[0][1] < 1e-9, "{:?}", g[0]);
        // A face off the mode stays off it.
        let off: Vec<[f64; 3]> = base
            .iter()
            .map(|p| mesh::add(*p, [0.05 * p[0], 0.0, 0.0]))
            .collect();
        let g = generalisation(&f.model, &[off]).unwrap();
        assert!(g[0][1] > 0.5 * g[0][0], "{:?}", g[0]);
    }

    #[test]
    fn the_mean_is_as_specific_as_its_distance_to_the_nearest_face() {
        let (faces, base) = one_mode(6, 50);
        let f = fit(&faces, &base, Alignment::Rigid, 10).unwrap();
        let s = specificity(&f.model, &f.aligned, 20, 3, &SPECIFICITY_AT);
        assert_eq!(s[0].0, 0);
        let nearest = f
            .aligned
            .iter()
            .map(|t| mean_distance(&f.model.mean, t))
            .fold(f64::INFINITY, f64::min);
        assert!((s[0].1 - nearest).abs() < 1e-12 && s[0].2 < 1e-12, "{s:?}");
        // The same seed gives the same numbers; another seed others.
        assert_eq!(s, specificity(&f.model, &f.aligned, 20, 3, &SPECIFICITY_AT));
        assert_ne!(s, specificity(&f.model, &f.aligned, 20, 4, &SPECIFICITY_AT));
        // Measured at 0, 1 and the model's count (1): two points.
        assert_eq!(s.iter().map(|p| p.0).collect::<Vec<_>>(), vec![0, 1]);
    }

    #[test]
    fn cross_validation_holds_out_every_face_once() {
        let (faces, base) = one_mode(10, 40);
        let cv = cross_validated(&faces, &base, Alignment::Rigid, 10, FOLDS)
            .unwrap()
            .unwrap();
        assert_eq!(cv.len(), 10);
        // A one-mode family: one component rebuilds every held-out face
        // (the two ends are extrapolated, still exactly on the mode).
        for e in &cv {
            assert_eq!(e.len(), 2);
            assert!(e[1] < 1e-9, "{e:?}");
        }
        // Faces 4 and 5 are their folds' means (the other face of each
        // fold mirrors them); the others are not.
        assert_eq!(cv.iter().filter(|e| e[0] > 0.01).count(), 8, "{cv:?}");
        assert!(
            cross_validated(&faces[..4], &base, Alignment::Rigid, 10, FOLDS)
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn rows_run_from_the_mean_to_every_component() {
        let (faces, base) = one_mode(8, 30);
        let f = fit(&faces, &base, Alignment::Rigid, 10).unwrap();
        let g = generalisation(&f.model, &f.aligned[..2]).unwrap();
        let s = specificity(&f.model, &f.aligned, 5, 1, &SPECIFICITY_AT);
        let r = rows(&f.model, &g, &s);
        assert_eq!(r.len(), f.model.n_components() + 1);
        assert_eq!(r[0].variance_mm2, None);
        assert_eq!(r[0].explained, 0.0);
        assert!((r.last().unwrap().explained - 1.0).abs() < 1e-9);
        assert!(r.iter().all(|r| r.generalisation_mean_mm.is_some()));
        assert!(r[0].specificity_mean_mm.is_some());
    }
}
