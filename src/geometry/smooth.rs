//! Taubin lambda|mu smoothing (Taubin 1995; thesis 3.2.2).
//!
//! One iteration is a shrinking step `p += lambda * U(p)` followed by an
//! inflating step `p += mu * U(p)` with mu < -lambda < 0, where `U` is the
//! umbrella operator (mean of the 1-ring minus the vertex). The pair acts
//! as a low-pass filter that, unlike plain Laplacian smoothing, barely
//! shrinks the surface. Thesis defaults: 10 iterations, lambda 0.5,
//! mu -0.51. Boundary vertices are smoothed like the others (the thesis
//! does not say otherwise). Vertex order and topology are unchanged.

use crate::limits;
use crate::mesh::{Adjacency, Mesh};
use serde::{Deserialize, Serialize};

/// Parameters of Taubin smoothing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaubinParams {
    /// Number of lambda|mu iteration pairs (thesis: 10; 0 disables).
    pub iterations: u32,
    /// Shrinking factor (thesis: 0.5).
    pub lambda: f64,
    /// Inflating factor (thesis: -0.51).
    pub mu: f64,
}

impl Default for TaubinParams {
    fn default() -> Self {
        TaubinParams {
            iterations: 10,
            lambda: 0.5,
            mu: -0.51,
        }
    }
}

impl TaubinParams {
    /// The bounds of `[smooth]` ([`crate::limits`]).
    pub fn check_bounds(&self) -> crate::Result<()> {
        limits::count(
            "smooth.iterations",
            self.iterations.into(),
            0,
            limits::SMOOTH_ITERATIONS,
        )
    }

    /// Checks the parameters; the message names the offending key.
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.lambda > 0.0 && self.lambda < 1.0) {
            return Err(crate::Error::setting(
                "smooth",
                format!("smooth.lambda must be in (0, 1), not {}", self.lambda),
            ));
        }
        if !(self.mu < -self.lambda && self.mu > -1.0) {
            return Err(crate::Error::setting(
                "smooth",
                format!(
                    "smooth.mu must be in (-1, -lambda) = (-1, {}), not {}",
                    -self.lambda, self.mu
                ),
            ));
        }
        Ok(())
    }
}

/// Smooths `mesh` in place.
pub fn taubin(mesh: &mut Mesh, params: &TaubinParams) {
    let adj = mesh.adjacency();
    taubin_positions(&mut mesh.positions, &adj, params);
}

/// Smooths `positions` in place under the adjacency `adj`.
pub fn taubin_positions(positions: &mut [[f64; 3]], adj: &Adjacency, params: &TaubinParams) {
    let mut delta = vec![[0.0f64; 3]; positions.len()];
    for _ in 0..params.iterations {
        for factor in [params.lambda, params.mu] {
            umbrella(positions, adj, &mut delta);
            for (p, d) in positions.iter_mut().zip(&delta) {
                for k in 0..3 {
                    p[k] += factor * d[k];
                }
            }
        }
    }
}

/// `out[i] = mean(p[j] for j in 1-ring(i)) - p[i]` (zero for isolated vertices).
pub fn umbrella(p: &[[f64; 3]], adj: &Adjacency, out: &mut [[f64; 3]]) {
    for (i, o) in out.iter_mut().enumerate() {
        let nb = adj.neighbours(i);
        if nb.is_empty() {
            *o = [0.0; 3];
            continue;
        }
        let mut s = [0.0; 3];
        for &j in nb {
            let q = p[j as usize];
            s[0] += q[0];
            s[1] += q[1];
            s[2] += q[2];
        }
        let w = 1.0 / nb.len() as f64;
        *o = [s[0] * w - p[i][0], s[1] * w - p[i][1], s[2] * w - p[i][2]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, f: impl Fn(f64, f64) -> f64) -> Mesh {
        let mut pos = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64);
                pos.push([x, y, f(x, y)]);
            }
        }
        let mut tri = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                let b = a + 1;
                let c = a + n as u32;
                let d = c + 1;
                tri.push([a, b, d]);
                tri.push([a, d, c]);
            }
        }
        Mesh::new(pos, tri)
    }

    #[test]
    fn a_plane_is_a_fixed_point_in_its_normal_direction() {
        let mut m = grid(20, |x, y| 0.3 * x - 0.2 * y + 1.0);
        taubin(&mut m, &TaubinParams::default());
        for p in &m.positions {
            assert!((p[2] - (0.3 * p[0] - 0.2 * p[1] + 1.0)).abs() < 1e-12);
        }
    }

    #[test]
    fn high_frequency_noise_is_damped_and_low_frequency_kept() {
        let f = |x: f64, y: f64| {
            0.1 * (std::f64::consts::PI * x).sin() * (std::f64::consts::PI * y).sin()
        };
        let n = 41;
        let mut m = grid(n, f);
        for (k, p) in m.positions.iter_mut().enumerate() {
            let (i, j) = (k % n, k / n);
            p[2] += if (i + j) % 2 == 0 { 0.01 } else { -0.01 };
        }
        taubin(&mut m, &TaubinParams::default());
        // Interior residual against the smooth surface drops from 0.01.
        let mut worst: f64 = 0.0;
        for (k, p) in m.positions.iter().enumerate() {
            let (i, j) = (k % n, k / n);
            if i > 3 && j > 3 && i < n - 4 && j < n - 4 {
                worst = worst.max((p[2] - f(p[0], p[1])).abs());
            }
        }
        assert!(worst < 0.002, "residual {worst}");
    }

    #[test]
    fn parameters_are_checked() {
        assert!(TaubinParams::default().validate().is_ok());
        let bad = TaubinParams {
            mu: -0.4,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("smooth.mu"));
    }
}
