//! Rotations as 3 x 3 matrices: composition, Rodrigues' formula, angles,
//! and the turns of a direction about the front axis.

use crate::geometry::features::VertexFeatures;
use crate::mesh::{self, Mesh};

/// The transpose (for a rotation, its inverse).
pub fn transpose(r: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [
        [r[0][0], r[1][0], r[2][0]],
        [r[0][1], r[1][1], r[2][1]],
        [r[0][2], r[1][2], r[2][2]],
    ]
}

/// The product `a b`: the rotation `b` then `a`.
pub fn compose(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// `r p`.
pub fn rotate(r: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [mesh::dot(r[0], p), mesh::dot(r[1], p), mesh::dot(r[2], p)]
}

/// The rotation by `w` (axis times angle, radians; Rodrigues).
pub(super) fn rodrigues(w: [f64; 3]) -> [[f64; 3]; 3] {
    let th = mesh::norm(w);
    if th < 1e-15 {
        return [[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]];
    }
    let k = mesh::scale(w, 1.0 / th);
    let (s, c) = th.sin_cos();
    let v = 1.0 - c;
    [
        [
            c + k[0] * k[0] * v,
            k[0] * k[1] * v - k[2] * s,
            k[0] * k[2] * v + k[1] * s,
        ],
        [
            k[1] * k[0] * v + k[2] * s,
            c + k[1] * k[1] * v,
            k[1] * k[2] * v - k[0] * s,
        ],
        [
            k[2] * k[0] * v - k[1] * s,
            k[2] * k[1] * v + k[0] * s,
            c + k[2] * k[2] * v,
        ],
    ]
}

/// The rotation by `deg` degrees about `axis` (any length but zero).
pub fn rotation(axis: [f64; 3], deg: f64) -> [[f64; 3]; 3] {
    rodrigues(mesh::scale(axis, deg.to_radians() / mesh::norm(axis)))
}

/// The whole angle (degrees) of the rotation `r`.
pub fn rotation_angle(r: &[[f64; 3]; 3]) -> f64 {
    (0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// The rotation by `deg` degrees about the front axis (+y), +x toward +z.
pub(super) fn about_front(deg: f64) -> [[f64; 3]; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]]
}

pub(super) fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    mesh::dot(a, b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The average face's up (`R ẑ`) under the rotation `r`.
pub(super) fn up_vector(r: &[[f64; 3]; 3]) -> [f64; 3] {
    [r[0][2], r[1][2], r[2][2]]
}

/// `mesh` and its `features` turned by `r` about `centre`: positions,
/// normals and principal directions (the scalar features do not change
/// with a rotation).
pub fn turned(
    mesh: &Mesh,
    features: &VertexFeatures,
    r: &[[f64; 3]; 3],
    centre: [f64; 3],
) -> (Mesh, VertexFeatures) {
    let mut m = mesh.clone();
    for p in &mut m.positions {
        *p = turn_about(r, centre, *p);
    }
    let mut f = features.clone();
    for v in [&mut f.normals, &mut f.dir1, &mut f.dir2] {
        for x in v.iter_mut() {
            *x = rotate(r, *x);
        }
    }
    (m, f)
}

/// `p` turned by `r` about `centre`.
pub fn turn_about(r: &[[f64; 3]; 3], centre: [f64; 3], p: [f64; 3]) -> [f64; 3] {
    mesh::add(rotate(r, mesh::sub(p, centre)), centre)
}
