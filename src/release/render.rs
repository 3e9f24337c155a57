//! Face renders shared by the release figures ([`super::figures`],
//! [`super::model_figures`]): the figure specification, the two views,
//! their common screen layout and the shaded, z-buffered render of a mesh
//! into one panel.

use super::canvas::{Canvas, Raster, RasterVertex, WHITE};
use crate::mesh::Mesh;

/// A figure's file (relative to the release folder) and pixel size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FigureSpec {
    /// Path relative to the release folder.
    pub file: &'static str,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// A view direction for the face renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum View {
    /// From +y (in front of the face): screen right is -x (the subject's left).
    Front,
    /// From +x (the subject's right): screen right is +y (the face looks right).
    Side,
}

impl View {
    /// (right, up, toward the viewer) in the canonical frame.
    fn basis(self) -> [[f64; 3]; 3] {
        match self {
            View::Front => [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
            View::Side => [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
        }
    }

    fn project(self, p: [f64; 3]) -> [f64; 3] {
        let b = self.basis();
        b.map(|a| a[0] * p[0] + a[1] * p[1] + a[2] * p[2])
    }
}

/// Screen placement shared by the views of one figure: millimetres per
/// pixel and the centre of each view's projected bounding box.
pub(super) struct Layout {
    pub(super) px_per_mm: f64,
    pub(super) centres: Vec<(f64, f64)>,
}

pub(super) fn layout(mesh: &Mesh, views: &[View], w: f64, h: f64) -> Layout {
    let mut px_per_mm = f64::INFINITY;
    let mut centres = Vec::new();
    for v in views {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &mesh.positions {
            let q = v.project(*p);
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
        let (du, dv) = ((hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9));
        px_per_mm = px_per_mm.min(0.9 * w / du).min(0.9 * h / dv);
        centres.push(((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0));
    }
    if !px_per_mm.is_finite() {
        px_per_mm = 1.0;
    }
    Layout { px_per_mm, centres }
}

/// Where and how the two views of a face figure are drawn.
#[derive(Debug, Clone, Copy)]
pub(super) struct Panels {
    /// Top left corner of the first view.
    pub(super) x0: i32,
    /// Top edge.
    pub(super) y0: i32,
    /// Size of each view, pixels.
    pub(super) w: u32,
    /// Height of each view.
    pub(super) h: u32,
    /// Gap between the views.
    pub(super) gap: i32,
    /// Ambient share of the lighting (higher keeps colours truer).
    pub(super) ambient: f64,
}

/// Renders `mesh` with per-vertex `colors` (0-255) from `view` into a
/// panel-sized canvas (drawn at twice the size and averaged down), with
/// `px_per_mm` and the view's centre from [`layout`].
pub(super) fn render(
    mesh: &Mesh,
    colors: &[[f64; 3]],
    view: View,
    p: &Panels,
    px_per_mm: f64,
    centre: (f64, f64),
) -> Canvas {
    const SS: u32 = 2;
    let (w, h) = (p.w, p.h);
    let mut r = Raster::new(w * SS, h * SS, WHITE, [-0.35, 0.45, 0.82], p.ambient);
    let normals = mesh.vertex_normals();
    let b = view.basis();
    let s = px_per_mm * SS as f64;
    let (cx, cy) = (w as f64 * SS as f64 / 2.0, h as f64 * SS as f64 / 2.0);
    let verts: Vec<RasterVertex> = mesh
        .positions
        .iter()
        .zip(&normals)
        .zip(colors)
        .map(|((p, n), col)| {
            let q = view.project(*p);
            RasterVertex {
                x: cx + (q[0] - centre.0) * s,
                y: cy - (q[1] - centre.1) * s,
                depth: q[2],
                normal: b.map(|a| a[0] * n[0] + a[1] * n[1] + a[2] * n[2]),
                color: *col,
            }
        })
        .collect();
    for t in &mesh.triangles {
        let [a, bb, c] = t.map(|i| verts.get(i as usize).copied());
        if let (Some(a), Some(bb), Some(c)) = (a, bb, c) {
            r.triangle([a, bb, c]);
        }
    }
    r.canvas.downsample(SS)
}

/// The skin colour of the face renders (0-255).
pub(super) const SKIN: [f64; 3] = [214.0, 196.0, 178.0];
