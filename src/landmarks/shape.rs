//! A statistical shape model of landmark configurations (not in the
//! thesis): the mean and main modes of variation of the training faces'
//! ground-truth landmarks after generalised Procrustes alignment.
//!
//! Online it checks a face's detected landmarks: the model is fitted to
//! them (a similarity transform and regularised mode weights), and the
//! landmark farthest from the fit is flagged when it lies more than a
//! threshold away; the fit is repeated without it, up to a set number of
//! flags. [`super::detect`] then detects each flagged landmark again around
//! the point the fit predicts. A classifier that picked a wrong corner far
//! from its seed is caught this way; the rigid check
//! ([`super::detect::shape_outliers`]) has no modes and catches only faces
//! in the wrong frame.

use super::{LandmarkName, Landmarks};
use crate::error::{Error, Result};
use crate::geometry::tps::{apply_linear, umeyama};
use crate::mesh;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Settings of the shape model (`[train.shape]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeParams {
    /// The landmarks of the model (at least 5; every one must be detected
    /// online and present in the training faces' ground truth).
    pub landmarks: Vec<LandmarkName>,
    /// Modes of variation kept.
    #[serde(default = "default_modes")]
    pub modes: usize,
    /// A landmark farther than this (mm) from the fit is flagged.
    #[serde(default = "default_threshold")]
    pub threshold_mm: f64,
    /// At most this many landmarks are flagged per face.
    #[serde(default = "default_max_flagged")]
    pub max_flagged: usize,
}

fn default_modes() -> usize {
    8
}
fn default_threshold() -> f64 {
    3.0
}
fn default_max_flagged() -> usize {
    3
}

/// Rounds of the alternating fit (transform, then mode weights).
const FIT_ROUNDS: usize = 4;

/// Fewest landmarks the fit keeps (a similarity has 7 degrees of freedom).
pub const MIN_FIT: usize = 4;

impl ShapeParams {
    /// Checks the settings; the message names the key.
    pub fn validate(&self) -> Result<()> {
        let ctx = "[train.shape]";
        let mut names = self.landmarks.clone();
        names.sort();
        names.dedup();
        if names.len() != self.landmarks.len() || names.len() <= MIN_FIT {
            return Err(Error::setting(
                ctx,
                format!(
                    "landmarks = {:?}; give at least {} different names",
                    self.landmarks,
                    MIN_FIT + 1
                ),
            ));
        }
        if self.modes == 0 {
            return Err(Error::setting(ctx, "modes = 0; give at least 1"));
        }
        if !(self.threshold_mm > 0.0 && self.threshold_mm.is_finite()) {
            return Err(Error::setting(
                ctx,
                format!(
                    "threshold_mm = {}; give a finite value > 0",
                    self.threshold_mm
                ),
            ));
        }
        if self.max_flagged + MIN_FIT > self.landmarks.len() {
            return Err(Error::setting(
                ctx,
                format!(
                    "max_flagged = {} of {} landmarks would leave fewer than {MIN_FIT} to fit; lower it",
                    self.max_flagged,
                    self.landmarks.len()
                ),
            ));
        }
        Ok(())
    }
}

/// The trained shape model, as saved in the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeModel {
    /// The settings it was trained with.
    pub params: ShapeParams,
    /// Training faces it was fitted on.
    pub faces: usize,
    /// The mean configuration, one point per landmark (model frame, mm).
    pub mean: Vec<[f64; 3]>,
    /// The modes, each `3 × landmarks` long (x, y, z per landmark), unit length.
    pub modes: Vec<Vec<f64>>,
    /// The variance of each mode (mm²).
    pub variances: Vec<f64>,
}

/// A landmark the fit flagged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Flagged {
    /// The landmark.
    pub name: LandmarkName,
    /// Its distance (mm) from the fit that flagged it.
    pub residual_mm: f64,
    /// Where the final fit (without any flagged landmark) puts it (mm, the
    /// face's frame).
    pub predicted: [f64; 3],
}

/// `t` (as `umeyama` returns it) inverted: `q -> (sR)^-1 (q - c)`.
fn invert(t: &([[f64; 3]; 3], [f64; 3]), q: [f64; 3]) -> [f64; 3] {
    let (r, c) = t;
    let s2 = mesh::dot(r[0], r[0]);
    let d = mesh::sub(q, *c);
    // (sR)^-1 = (sR)^T / s^2.
    [
        (r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2]) / s2,
        (r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2]) / s2,
        (r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2]) / s2,
    ]
}

impl ShapeModel {
    /// Fits the model to `configurations` (each the ground truth of one
    /// face, in `params.landmarks` order, mm): five rounds of generalised
    /// Procrustes alignment to the mean (a similarity each; the mean keeps
    /// the first face's scale), then the leading eigenvectors of the
    /// aligned configurations' covariance. Fails with fewer faces than
    /// `modes + 2`.
    pub fn fit(params: &ShapeParams, configurations: &[Vec<[f64; 3]>]) -> Result<ShapeModel> {
        params.validate()?;
        let ctx = "shape model training";
        let n = params.landmarks.len();
        let f = configurations.len();
        if f < params.modes + 2 {
            return Err(Error::input(
                ctx,
                format!(
                    "{f} training faces have all of {:?}; give at least modes + 2 = {}, or lower modes",
                    params.landmarks,
                    params.modes + 2
                ),
            ));
        }
        if let Some(c) = configurations.iter().find(|c| c.len() != n) {
            return Err(Error::input(
                ctx,
                format!("a configuration has {} points, not {n}", c.len()),
            ));
        }
        let mut mean = configurations[0].clone();
        let mut aligned = configurations.to_vec();
        for _ in 0..5 {
            for (a, c) in aligned.iter_mut().zip(configurations) {
                let t = umeyama(c, &mean, None)?;
                *a = c.iter().map(|p| apply_linear(&t, *p)).collect();
            }
            let mut next = vec![[0.0; 3]; n];
            for a in &aligned {
                for (m, p) in next.iter_mut().zip(a) {
                    *m = mesh::add(*m, mesh::scale(*p, 1.0 / f as f64));
                }
            }
            // Keep the mean at the first face's size and place.
            let t = umeyama(&next, &configurations[0], None)?;
            mean = next.iter().map(|p| apply_linear(&t, *p)).collect();
        }
        let flat_mean: Vec<f64> = mean.iter().flatten().copied().collect();
        let d = 3 * n;
        let mut cov = DMatrix::<f64>::zeros(d, d);
        for a in &aligned {
            let x =
                DVector::from_iterator(d, a.iter().flatten().zip(&flat_mean).map(|(v, m)| v - m));
            cov += &x * x.transpose();
        }
        cov /= (f - 1) as f64;
        let eig = cov.symmetric_eigen();
        let mut order: Vec<usize> = (0..d).collect();
        // Largest first; ties by index, so the order is deterministic.
        order.sort_by(|&i, &j| {
            eig.eigenvalues[j]
                .total_cmp(&eig.eigenvalues[i])
                .then(i.cmp(&j))
        });
        let mut modes = Vec::new();
        let mut variances = Vec::new();
        for &k in order.iter().take(params.modes) {
            let var = eig.eigenvalues[k];
            if !(var > 1e-12) {
                break;
            }
            let mut v: Vec<f64> = eig.eigenvectors.column(k).iter().copied().collect();
            // A fixed sign: the largest entry positive.
            let big = v
                .iter()
                .enumerate()
                .fold(0, |b, (i, x)| if x.abs() > v[b].abs() { i } else { b });
            if v[big] < 0.0 {
                v.iter_mut().for_each(|x| *x = -*x);
            }
            modes.push(v);
            variances.push(var);
        }
        Ok(ShapeModel {
            params: params.clone(),
            faces: f,
            mean,
            modes,
            variances,
        })
    }

    /// Checks that the parts fit together.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        let n = self.params.landmarks.len();
        let ok = self.mean.len() == n
            && self.modes.len() == self.variances.len()
            && self.modes.iter().all(|m| m.len() == 3 * n)
            && self.variances.iter().all(|v| *v > 0.0 && v.is_finite())
            && self.mean.iter().flatten().all(|v| v.is_finite());
        if ok {
            Ok(())
        } else {
            Err(Error::input(
                "trained landmark model, shape model",
                "its mean, modes and variances do not fit its landmarks; retrain the model",
            ))
        }
    }

    /// The model fitted to the points `idx` (indices into the model's
    /// landmarks) of `points`: a similarity from the face to the model
    /// frame, mode weights by ridge regression with each mode's inverse
    /// variance as its penalty (the maximum a posteriori weights for 1 mm²
    /// of noise per coordinate), and every landmark's position under the
    /// fit in the face's frame.
    fn fit_to(&self, points: &[Option<[f64; 3]>], idx: &[usize]) -> Result<Vec<[f64; 3]>> {
        let src: Vec<[f64; 3]> = idx.iter().filter_map(|&i| points[i]).collect();
        let mut target: Vec<[f64; 3]> = idx.iter().map(|&i| self.mean[i]).collect();
        let mut t = umeyama(&src, &target, None)?;
        // Alternate: the weights for this transform, then the transform
        // onto the configuration they give.
        for _ in 0..FIT_ROUNDS {
            let full = self.shape_of(&t, points, idx)?;
            target = idx.iter().map(|&i| full[i]).collect();
            t = umeyama(&src, &target, None)?;
        }
        let full = self.shape_of(&t, points, idx)?;
        Ok(full.iter().map(|p| invert(&t, *p)).collect())
    }

    /// Mode weights for the points `idx` of `points` under transform `t`
    /// (face to model frame), and the full configuration (model frame)
    /// they give.
    fn shape_of(
        &self,
        t: &([[f64; 3]; 3], [f64; 3]),
        points: &[Option<[f64; 3]>],
        idx: &[usize],
    ) -> Result<Vec<[f64; 3]>> {
        let k = self.modes.len();
        let mut a = DMatrix::<f64>::from_diagonal(&DVector::from_iterator(
            k,
            self.variances.iter().map(|v| 1.0 / v),
        ));
        let mut b = DVector::<f64>::zeros(k);
        for &i in idx {
            let Some(p) = points[i] else { continue };
            let r = mesh::sub(apply_linear(t, p), self.mean[i]);
            for (ax, r_ax) in r.iter().enumerate() {
                for pi in 0..k {
                    let mp = self.modes[pi][3 * i + ax];
                    b[pi] += mp * r_ax;
                    for q in 0..k {
                        a[(pi, q)] += mp * self.modes[q][3 * i + ax];
                    }
                }
            }
        }
        let c = a.cholesky().map(|ch| ch.solve(&b)).ok_or_else(|| {
            Error::numerical("shape model fit", "the normal equations are singular")
        })?;
        Ok((0..self.mean.len())
            .map(|i| {
                let mut p = self.mean[i];
                for (m, w) in self.modes.iter().zip(c.iter()) {
                    for (ax, v) in p.iter_mut().enumerate() {
                        *v += w * m[3 * i + ax];
                    }
                }
                p
            })
            .collect())
    }
}

impl ShapeModel {
    /// Checks `found` against the model (see the module notes): returns
    /// the flagged landmarks, worst first, each with the position the final
    /// fit predicts. Landmarks of the model that `found` lacks are left out
    /// of the fit; with fewer than [`MIN_FIT`] + 1 present, nothing is
    /// checked.
    pub fn check(&self, found: &Landmarks) -> Result<Vec<Flagged>> {
        let names = &self.params.landmarks;
        let points: Vec<Option<[f64; 3]>> = names.iter().map(|n| found.get(*n)).collect();
        let mut idx: Vec<usize> = (0..names.len()).filter(|&i| points[i].is_some()).collect();
        let mut out: Vec<Flagged> = Vec::new();
        if idx.len() <= MIN_FIT {
            return Ok(out);
        }
        loop {
            let fit = self.fit_to(&points, &idx)?;
            for f in out.iter_mut() {
                let i = names.iter().position(|n| *n == f.name).unwrap_or(0);
                f.predicted = fit[i];
            }
            if out.len() >= self.params.max_flagged || idx.len() <= MIN_FIT {
                break;
            }
            let Some((worst, r)) = idx
                .iter()
                .filter_map(|&i| points[i].map(|p| (i, mesh::dist(p, fit[i]))))
                .fold(None, |b: Option<(usize, f64)>, x| match b {
                    Some(b) if b.1 >= x.1 => Some(b),
                    _ => Some(x),
                })
            else {
                break;
            };
            if r <= self.params.threshold_mm {
                break;
            }
            out.push(Flagged {
                name: names[worst],
                residual_mm: r,
                predicted: fit[worst],
            });
            idx.retain(|&i| i != worst);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: usize = 8;

    fn names() -> Vec<LandmarkName> {
        LandmarkName::ALL[..N].to_vec()
    }

    /// A face-sized configuration with two modes: `a` widens points 0 and 1
    /// along x, `b` lowers point 3.
    fn shape(a: f64, b: f64) -> Vec<[f64; 3]> {
        let mut p = vec![
            [-30.0, 0.0, 30.0],
            [30.0, 0.0, 30.0],
            [0.0, 20.0, 0.0],
            [0.0, 5.0, -30.0],
            [-20.0, -5.0, -40.0],
            [20.0, -5.0, -40.0],
            [0.0, -10.0, 60.0],
            [-45.0, -25.0, 10.0],
        ];
        p[0][0] -= a;
        p[1][0] += a;
        p[3][2] -= b;
        p
    }

    /// `p` under a similarity: rotation by `angle` about (1, 2, 3), scale
    /// `s`, shift `c`.
    fn moved(p: &[[f64; 3]], angle: f64, s: f64, c: [f64; 3]) -> Vec<[f64; 3]> {
        let k = mesh::scale([1.0, 2.0, 3.0], 1.0 / 14f64.sqrt());
        let (sn, cs) = angle.sin_cos();
        p.iter()
            .map(|v| {
                // Rodrigues.
                let kxv = mesh::cross(k, *v);
                let kv = mesh::dot(k, *v);
                let r = mesh::add(
                    mesh::add(mesh::scale(*v, cs), mesh::scale(kxv, sn)),
                    mesh::scale(k, kv * (1.0 - cs)),
                );
                mesh::add(mesh::scale(r, s), c)
            })
            .collect()
    }

    fn params() -> ShapeParams {
        ShapeParams {
            landmarks: names(),
            modes: 2,
            threshold_mm: 2.0,
            max_flagged: 2,
        }
    }

    fn trained() -> ShapeModel {
        let faces: Vec<Vec<[f64; 3]>> = (0..40)
            .map(|i| {
                let t = i as f64;
                let p = shape(6.0 * (1.3 * t).sin(), 5.0 * (0.7 * t + 1.0).cos());
                moved(
                    &p,
                    0.05 * (t - 20.0),
                    1.0 + 0.01 * (t - 20.0),
                    [t, -t, 2.0 * t],
                )
            })
            .collect();
        ShapeModel::fit(&params(), &faces).unwrap()
    }

    fn as_landmarks(p: &[[f64; 3]]) -> Landmarks {
        let mut l = Landmarks::new();
        for (n, q) in names().iter().zip(p) {
            l.insert(*n, *q);
        }
        l
    }

    #[test]
    fn a_face_in_the_models_span_passes_and_a_moved_landmark_is_flagged_and_predicted() {
        let model = trained();
        model.validate().unwrap();
        assert_eq!(model.modes.len(), 2);
        // The two modes' variances (measured 20.4 and 6.4 mm²): below the
        // weights' 36 and 12.5 mm² because the alignment absorbs part of
        // each into the scale and rotation, but far above the rest.
        assert!(
            model.variances[0] > 10.0 && model.variances[1] > 5.0,
            "{:?}",
            model.variances
        );
        // A new face the modes span, under a new similarity: nothing flagged.
        let truth = moved(&shape(-4.0, 3.0), 0.4, 0.9, [5.0, 7.0, -3.0]);
        let found = as_landmarks(&truth);
        assert!(model.check(&found).unwrap().is_empty());
        let idx: Vec<usize> = (0..N).collect();
        let pts: Vec<Option<[f64; 3]>> = truth.iter().map(|p| Some(*p)).collect();
        let fit = model.fit_to(&pts, &idx).unwrap();
        // Within the ridge's pull toward the mean: a weight w with variance
        // v (mm²) comes out as w v / (v + 1), which moves point 3 (weight
        // 3 / 0.9 mm on the 6.4 mm² mode) by 0.45 mm at most (measured
        // 0.32 mm).
        for (f, t) in fit.iter().zip(&truth) {
            assert!(mesh::dist(*f, *t) < 0.5, "fit {f:?} vs {t:?}");
        }
        // Point 5 moved 6 mm: flagged alone, and predicted back near its place.
        let mut bad = found.clone();
        let n5 = names()[5];
        bad.insert(n5, mesh::add(truth[5], [0.0, 6.0, 0.0]));
        let flagged = model.check(&bad).unwrap();
        assert_eq!(flagged.len(), 1, "{flagged:?}");
        assert_eq!(flagged[0].name, n5);
        // Its residual is from the fit that still held it, which absorbs
        // part of the move (measured 3.6 mm).
        assert!(flagged[0].residual_mm > 3.0, "{flagged:?}");
        assert!(
            mesh::dist(flagged[0].predicted, truth[5]) < 0.3,
            "{flagged:?}"
        );
        // A landmark the face lacks is left out of the fit.
        let mut partial = bad.clone();
        partial.0.remove(&names()[2]);
        let flagged = model.check(&partial).unwrap();
        assert_eq!(flagged.iter().map(|f| f.name).collect::<Vec<_>>(), vec![n5]);
        // Two moved points, at most max_flagged = 2 flags, worst first.
        let mut two = bad.clone();
        two.insert(names()[6], mesh::add(truth[6], [9.0, 0.0, 0.0]));
        let flagged = model.check(&two).unwrap();
        let got: Vec<LandmarkName> = flagged.iter().map(|f| f.name).collect();
        assert_eq!(got, vec![names()[6], n5]);
        assert!(
            mesh::dist(flagged[0].predicted, truth[6]) < 0.3,
            "{flagged:?}"
        );
    }

    #[test]
    fn bad_settings_and_too_few_faces_are_errors_that_say_what_to_do() {
        let mut p = params();
        p.landmarks.truncate(MIN_FIT);
        assert!(p.validate().unwrap_err().to_string().contains("at least 5"));
        let mut p = params();
        p.max_flagged = 5;
        assert!(p.validate().unwrap_err().to_string().contains("lower it"));
        let mut p = params();
        p.threshold_mm = 0.0;
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("threshold_mm"));
        let faces = vec![shape(0.0, 0.0); 3];
        let e = ShapeModel::fit(&params(), &faces).unwrap_err().to_string();
        assert!(e.contains("lower modes"), "{e}");
    }
}
