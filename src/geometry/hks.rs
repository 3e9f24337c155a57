//! Heat-kernel signatures (Sun, Ovsjanikov and Guibas 2009; thesis 3.2.2).
//!
//! `HKS(x, t) = Σ_i exp(−λ_i t) φ_i(x)²` over the computed Laplace-Beltrami
//! eigenpairs (see [`super::spectral`]; thesis: the 100 smallest), at
//! `steps` times (thesis: 100) sampled logarithmically on
//! `[4 ln 10 / λ_max, 4 ln 10 / λ_2]`, where `λ_max` is the largest
//! computed eigenvalue and `λ_2` the smallest non-zero one (the first above
//! `1e-8 λ_max`; a mesh with several components has several zeros). At the
//! first time the last mode has decayed to `10⁻⁴` of its weight, at the
//! last time the first non-constant mode has.
//!
//! Zero eigenvalues: the constant modes (`λ = 0`, `φ = 1/√area` of their
//! component) add the same `1 / area` at every time. [`ZeroModes::Include`]
//! (the default, the truncated heat kernel as defined) keeps them;
//! [`ZeroModes::Exclude`] drops them, which removes that offset. The
//! heat-trace-scaled variant ([`HksScaling::HeatTrace`], Sun et al. §4)
//! divides each time's signature by `Σ_i exp(−λ_i t)` over the same modes,
//! so that every time step contributes on a comparable scale.
//!
//! Evaluation is one matrix product: `(Φ ∘ Φ) · E` with
//! `E_it = exp(−λ_i t)`; the result is stored vertex by vertex.

use super::spectral::Eigenpairs;
use crate::error::{Error, Result};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use serde::{Deserialize, Serialize};

/// Whether the zero eigenvalues take part in the signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ZeroModes {
    /// Keep the constant modes (a `1 / area` offset at every time).
    #[default]
    Include,
    /// Leave them out.
    Exclude,
}

/// Normalisation of each time's signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HksScaling {
    /// The heat kernel's diagonal as is.
    #[default]
    None,
    /// Divided by the heat trace `Σ_i exp(−λ_i t)`.
    HeatTrace,
}

/// Heat-kernel signature settings (`features.hks` in the recipe).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HksParams {
    /// Eigenpairs used (thesis: 100); 0 turns the spectral features off.
    pub eigenpairs: usize,
    /// Time samples (thesis: 100).
    pub steps: usize,
    /// Zero eigenvalues (default `include`).
    pub zero_modes: ZeroModes,
    /// Scaling (default `none`).
    pub scaling: HksScaling,
}

impl Default for HksParams {
    fn default() -> Self {
        HksParams {
            eigenpairs: 100,
            steps: 100,
            zero_modes: ZeroModes::Include,
            scaling: HksScaling::None,
        }
    }
}

impl HksParams {
    /// Checks the parameters; the message names the recipe key.
    pub fn validate(&self) -> crate::Result<()> {
        if self.eigenpairs == 1 || self.eigenpairs > 2000 {
            return Err(Error::setting(
                "features.hks",
                format!(
                    "features.hks.eigenpairs must be 0 (off) or between 2 and 2000, not {}",
                    self.eigenpairs
                ),
            ));
        }
        if self.eigenpairs > 0 && !(1..=1000).contains(&self.steps) {
            return Err(Error::setting(
                "features.hks",
                format!(
                    "features.hks.steps must be between 1 and 1000, not {}",
                    self.steps
                ),
            ));
        }
        Ok(())
    }
}

/// Heat-kernel signatures of every vertex.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hks {
    /// The sample times, increasing.
    pub times: Vec<f64>,
    /// The steps (indices into `times`) whose values are held, increasing
    /// and without repeats: every step in a signature from
    /// [`heat_kernel_signature`]; in features read back from their compact
    /// form (`geometry::features::CompactFeatures::expand`) only the kept
    /// ones, so that they take memory only for the steps later stages read.
    pub steps: Vec<usize>,
    /// `values[v * steps.len() + j]` is vertex `v` at step `steps[j]`.
    pub values: Vec<f64>,
}

impl Hks {
    /// The held values of vertex `v`, one per entry of `steps` (one per
    /// time in a signature from [`heat_kernel_signature`]).
    pub fn vertex(&self, v: usize) -> &[f64] {
        let k = self.steps.len();
        &self.values[v * k..(v + 1) * k]
    }

    /// Where step `s` sits among the held steps, or `None` when it is not held.
    pub fn slot(&self, s: usize) -> Option<usize> {
        if self.steps.len() == self.times.len() {
            (s < self.steps.len()).then_some(s)
        } else {
            self.steps.binary_search(&s).ok()
        }
    }

    /// Vertex `v` at step `s`; NaN when step `s` is not held.
    pub fn value(&self, v: usize, s: usize) -> f64 {
        self.slot(s)
            .map_or(f64::NAN, |j| self.values[v * self.steps.len() + j])
    }
}

/// Vertices per panel of the evaluation.
const PANEL: usize = 2048;

/// Eigenvalues below this fraction of the largest count as zero.
const ZERO: f64 = 1e-8;

/// The thesis's sample times for `eigenvalues` (ascending): `steps`
/// logarithmically spaced times on `[4 ln 10 / λ_max, 4 ln 10 / λ_2]`.
/// Fails when no eigenvalue is above zero.
pub fn heat_times(eigenvalues: &[f64], steps: usize) -> Result<Vec<f64>> {
    let lmax = eigenvalues.iter().copied().fold(0.0f64, f64::max);
    let l2 = eigenvalues
        .iter()
        .copied()
        .filter(|&l| l > ZERO * lmax)
        .fold(f64::INFINITY, f64::min);
    if !(lmax > 0.0 && l2.is_finite()) {
        return Err(Error::numerical(
            "heat kernel signature",
            "no non-zero eigenvalue: the mesh has no connected part with more than one mode \
             among the computed ones (raise features.hks.eigenpairs)",
        ));
    }
    let c = 4.0 * std::f64::consts::LN_10;
    let (lo, hi) = ((c / lmax).ln(), (c / l2).ln());
    Ok((0..steps)
        .map(|s| {
            if steps == 1 {
                lo.exp()
            } else {
                (lo + (hi - lo) * s as f64 / (steps - 1) as f64).exp()
            }
        })
        .collect())
}

/// Heat-kernel signatures from eigenpairs at `times`.
pub fn heat_kernel_signature(
    eig: &Eigenpairs,
    times: &[f64],
    zero_modes: ZeroModes,
    scaling: HksScaling,
) -> Hks {
    let n = eig.vectors.nrows();
    let lmax = eig.values.iter().copied().fold(0.0f64, f64::max);
    let modes: Vec<usize> = (0..eig.values.len())
        .filter(|&i| zero_modes == ZeroModes::Include || eig.values[i] > ZERO * lmax)
        .collect();
    let k = modes.len();
    let nt = times.len();
    // Decay factors (k × nt); a tiny negative rounding of a zero
    // eigenvalue is read as zero.
    let mut decay = Mat::<f64>::from_fn(k, nt, |j, s| {
        (-(eig.values[modes[j]].max(0.0)) * times[s]).exp()
    });
    if scaling == HksScaling::HeatTrace {
        for s in 0..nt {
            let trace: f64 = (0..k).map(|j| decay[(j, s)]).sum();
            if trace > 0.0 {
                for j in 0..k {
                    decay[(j, s)] /= trace;
                }
            }
        }
    }
    // Vertex-major output, viewed as the row-major matrix (n × nt) =
    // (Φ ∘ Φ) · decay, computed panel by panel of vertices so that the
    // squared eigenvectors never exist in full.
    let mut values = vec![0.0f64; n * nt];
    let mut phi2 = Mat::<f64>::zeros(PANEL.min(n), k);
    let mut start = 0;
    while start < n {
        let rows = PANEL.min(n - start);
        for (j, &mode) in modes.iter().enumerate() {
            let src = eig.vectors.col(mode);
            let dst = &mut phi2.col_as_slice_mut(j)[..rows];
            for (r, d) in dst.iter_mut().enumerate() {
                let x = src[start + r];
                *d = x * x;
            }
        }
        let out = faer::MatMut::from_column_major_slice_mut(
            &mut values[start * nt..(start + rows) * nt],
            nt,
            rows,
        );
        matmul(
            out.transpose_mut(),
            Accum::Replace,
            phi2.as_ref().subrows(0, rows),
            decay.as_ref(),
            1.0,
            Par::Seq,
        );
        start += rows;
    }
    Hks {
        times: times.to_vec(),
        steps: (0..times.len()).collect(),
        values,
    }
}
