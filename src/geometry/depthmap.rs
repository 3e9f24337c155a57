//! A face's depth map: the front-most surface height along the viewing
//! axis (`+y` in the canonical frame) on a regular grid over `x` and `z`,
//! as a frontal range camera would see it. The trained landmark detector
//! reads the relief around a vertex from it (the surface's height at fixed
//! offsets, relative to the vertex) without a ray cast per offset.
//!
//! Built by rasterising every triangle's projection onto the `xz` plane:
//! a grid node inside the projection takes the triangle's interpolated
//! height, and the highest such height wins. A 65,000-vertex scan at 0.5 mm
//! takes a few milliseconds.

use crate::mesh::Mesh;

/// The depth map of one mesh.
#[derive(Debug, Clone)]
pub struct DepthMap {
    x0: f64,
    z0: f64,
    cell: f64,
    nx: usize,
    nz: usize,
    /// Height per node, row-major in `z`; NaN where no triangle covers it.
    y: Vec<f64>,
}

impl DepthMap {
    /// Rasterises `mesh` with grid spacing `cell` (mm, > 0). An empty mesh
    /// or a non-positive `cell` gives an empty map (every lookup `None`).
    pub fn new(mesh: &Mesh, cell: f64) -> DepthMap {
        let empty = DepthMap {
            x0: 0.0,
            z0: 0.0,
            cell: 1.0,
            nx: 0,
            nz: 0,
            y: Vec::new(),
        };
        let Some((lo, hi)) = mesh.bounds() else {
            return empty;
        };
        if !(cell > 0.0 && cell.is_finite() && lo.iter().chain(&hi).all(|v| v.is_finite())) {
            return empty;
        }
        let nx = ((hi[0] - lo[0]) / cell).floor() as usize + 1;
        let nz = ((hi[2] - lo[2]) / cell).floor() as usize + 1;
        let mut map = DepthMap {
            x0: lo[0],
            z0: lo[2],
            cell,
            nx,
            nz,
            y: vec![f64::NAN; nx * nz],
        };
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            map.rasterise(a, b, c);
        }
        map
    }

    fn rasterise(&mut self, a: [f64; 3], b: [f64; 3], c: [f64; 3]) {
        // Barycentric coordinates in the xz plane.
        let det = (b[0] - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (b[2] - a[2]);
        if det.abs() < 1e-12 {
            return;
        }
        let gx = |x: f64| (x - self.x0) / self.cell;
        let gz = |z: f64| (z - self.z0) / self.cell;
        let i0 = gx(a[0].min(b[0]).min(c[0])).ceil().max(0.0) as usize;
        let i1 = (gx(a[0].max(b[0]).max(c[0])).floor() as usize).min(self.nx - 1);
        let j0 = gz(a[2].min(b[2]).min(c[2])).ceil().max(0.0) as usize;
        let j1 = (gz(a[2].max(b[2]).max(c[2])).floor() as usize).min(self.nz - 1);
        let eps = -1e-9;
        for j in j0..=j1 {
            let z = self.z0 + j as f64 * self.cell;
            for i in i0..=i1 {
                let x = self.x0 + i as f64 * self.cell;
                let wb = ((x - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (z - a[2])) / det;
                let wc = ((b[0] - a[0]) * (z - a[2]) - (x - a[0]) * (b[2] - a[2])) / det;
                let wa = 1.0 - wb - wc;
                if wa < eps || wb < eps || wc < eps {
                    continue;
                }
                let y = wa * a[1] + wb * b[1] + wc * c[1];
                let cellv = &mut self.y[j * self.nx + i];
                if cellv.is_nan() || y > *cellv {
                    *cellv = y;
                }
            }
        }
    }

    /// The front-most surface height at `(x, z)`: bilinear between the four
    /// surrounding nodes when all are covered, else the mean of the covered
    /// ones; `None` off the surface.
    pub fn height(&self, x: f64, z: f64) -> Option<f64> {
        if self.nx == 0 {
            return None;
        }
        let u = (x - self.x0) / self.cell;
        let w = (z - self.z0) / self.cell;
        if !(u >= 0.0 && w >= 0.0) {
            return None;
        }
        let (i, j) = (u.floor() as usize, w.floor() as usize);
        if i >= self.nx || j >= self.nz {
            return None;
        }
        let (fu, fw) = (u - i as f64, w - j as f64);
        let at = |i: usize, j: usize| -> f64 {
            if i < self.nx && j < self.nz {
                self.y[j * self.nx + i]
            } else {
                f64::NAN
            }
        };
        let corners = [
            (at(i, j), (1.0 - fu) * (1.0 - fw)),
            (at(i + 1, j), fu * (1.0 - fw)),
            (at(i, j + 1), (1.0 - fu) * fw),
            (at(i + 1, j + 1), fu * fw),
        ];
        if corners.iter().all(|(h, _)| h.is_finite()) {
            return Some(corners.iter().map(|(h, wt)| h * wt).sum());
        }
        let covered: Vec<f64> = corners
            .iter()
            .filter(|(h, _)| h.is_finite())
            .map(|(h, _)| *h)
            .collect();
        (!covered.is_empty()).then(|| covered.iter().sum::<f64>() / covered.len() as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives;

    #[test]
    fn a_tilted_plane_is_reproduced_between_its_vertices() {
        let plane = primitives::height_field(21, 21, 10.0, |x, z| 0.3 * x - 0.2 * z + 5.0);
        let map = DepthMap::new(&plane, 0.37);
        for (x, z) in [(0.0, 0.0), (3.3, -7.1), (-9.9, 9.9), (9.5, -9.5)] {
            let h = map.height(x, z).expect("on the plane");
            assert!((h - (0.3 * x - 0.2 * z + 5.0)).abs() < 1e-9, "{x} {z}: {h}");
        }
        assert!(map.height(10.6, 0.0).is_none());
        assert!(map.height(0.0, -11.0).is_none());
    }

    #[test]
    fn a_sphere_shows_its_front_half() {
        let r = 10.0;
        let s = primitives::icosphere(5, r);
        let map = DepthMap::new(&s, 0.25);
        for (x, z) in [(0.0, 0.0), (4.0, 3.0), (-6.0, 5.0)] {
            let h = map.height(x, z).expect("inside the disc");
            let want = (r * r - x * x - z * z).sqrt();
            assert!((h - want).abs() < 0.05, "{x} {z}: {h} vs {want}");
        }
        assert!(map.height(10.5, 0.0).is_none());
    }
}
