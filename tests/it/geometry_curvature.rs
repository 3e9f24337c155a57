//! Principal curvatures (Rusinkiewicz 2004) against exact answers first,
//! then on real scans: the shape index at landmarks, invariance to a rigid
//! motion, and agreement with libigl's estimator (a committed fixture, see
//! `scripts/libigl_curvature.py`).

use crate::common;

use facecorpus::geometry::curvature::{principal_curvatures, Curvatures};
use facecorpus::geometry::features::{local_features, VertexFeatures};
use facecorpus::geometry::normals::{orient, vertex_normals, NormalParams, NormalWeighting};
use facecorpus::geometry::primitives;
use facecorpus::geometry::topology::EdgeTopology;
use facecorpus::io;
use facecorpus::mesh::{cross, dist, dot, norm, scale, sub, Mesh};
use facecorpus::LandmarkName;
use rand::{Rng, SeedableRng};
use std::path::Path;

fn curvatures(m: &Mesh) -> Curvatures {
    let topo = EdgeTopology::new(m.n_vertices(), &m.triangles);
    let p = NormalParams::default();
    let (tris, _) = orient(&m.positions, &m.triangles, &topo, p.orientation);
    let n = vertex_normals(&m.positions, &tris, p.weighting);
    principal_curvatures(&m.positions, &tris, &n.normals)
}

fn load(rel: &str) -> Mesh {
    let path = common::samples().join(rel);
    io::read_mesh(&path, None, &io::ReadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// An icosphere whose vertices were slid along the sphere by up to 30 % of
/// an edge, so that its triangles are irregular but still inscribed.
fn jittered_sphere(level: u32, radius: f64, seed: u64) -> Mesh {
    let mut m = primitives::icosphere(level, radius);
    let edge = dist(
        m.positions[m.triangles[0][0] as usize],
        m.positions[m.triangles[0][1] as usize],
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for p in &mut m.positions {
        let d = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        let q = [
            p[0] + 0.3 * edge * d[0],
            p[1] + 0.3 * edge * d[1],
            p[2] + 0.3 * edge * d[2],
        ];
        *p = scale(q, radius / norm(q));
    }
    m
}

#[test]
fn spheres_of_any_radius_have_both_curvatures_one_over_r() {
    for (level, r) in [(4, 0.5), (5, 10.0), (4, 250.0)] {
        for (label, m) in [
            ("icosphere", primitives::icosphere(level, r)),
            ("jittered", jittered_sphere(level, r, 7)),
        ] {
            let c = curvatures(&m);
            assert_eq!(c.undefined, 0);
            let worst =
                c.k1.iter()
                    .chain(&c.k2)
                    .map(|k| (k * r - 1.0).abs())
                    .fold(0.0, f64::max);
            // Max's normals are exact on an inscribed mesh, and so is each
            // face's fit; 1 % is the bound, the error is rounding.
            assert!(worst < 0.01, "{label} level {level} r {r}: {worst}");
            assert!(worst < 1e-9, "{label} level {level} r {r}: {worst}");
            let si = c.shape_index();
            assert!(si.iter().all(|&s| s > 0.999), "{label}: a sphere is a cap");
        }
    }
}

#[test]
fn a_cylinder_has_one_over_r_around_and_zero_along() {
    let (r, n_around) = (5.0, 96);
    let m = primitives::cylinder(n_around, 40, r, 30.0);
    let c = curvatures(&m);
    for v in 0..m.n_vertices() {
        assert!((c.k1[v] * r - 1.0).abs() < 0.01, "k1 {}", c.k1[v]);
        assert!(c.k2[v].abs() * r < 0.01, "k2 {}", c.k2[v]);
        // k1 runs around the axis (z), k2 along it.
        assert!(c.dir1[v][2].abs() < 1e-6, "dir1 {:?}", c.dir1[v]);
        assert!(
            (c.dir2[v][2].abs() - 1.0).abs() < 1e-6,
            "dir2 {:?}",
            c.dir2[v]
        );
        let radial = [m.positions[v][0] / r, m.positions[v][1] / r, 0.0];
        assert!(dot(c.dir1[v], radial).abs() < 1e-6);
    }
    let si = c.shape_index();
    assert!(
        si.iter().all(|&s| (s - 0.75).abs() < 0.01),
        "a cylinder is a ridge"
    );
}

#[test]
fn a_tilted_irregular_plane_has_zero_curvature() {
    let mut m = primitives::height_field(40, 30, 20.0, |_, _| 0.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // Jitter within the plane, then tilt: y = 0.3 x - 0.5 z + 2.
    for p in &mut m.positions {
        p[0] += rng.random_range(-0.3..0.3);
        p[2] += rng.random_range(-0.3..0.3);
        p[1] = 0.3 * p[0] - 0.5 * p[2] + 2.0;
    }
    let c = curvatures(&m);
    let worst =
        c.k1.iter()
            .chain(&c.k2)
            .map(|k| k.abs())
            .fold(0.0, f64::max);
    assert!(worst < 1e-12, "{worst}");
    assert!(c.shape_index().iter().all(|s| (s - 0.5).abs() < 1e-6));
}

#[test]
fn a_rigid_motion_leaves_real_scan_curvature_unchanged() {
    let m = load("meshmonk/DemoFace_10K.obj");
    let a = curvatures(&m);
    // Rotation about an oblique axis by 1 rad, then a translation.
    let axis = scale([1.0, 2.0, -0.5], 1.0 / norm([1.0, 2.0, -0.5]));
    let (s, c) = 1.0f64.sin_cos();
    let rot = |p: [f64; 3]| {
        let k = axis;
        let kxp = cross(k, p);
        let kp = dot(k, p);
        [
            p[0] * c + kxp[0] * s + k[0] * kp * (1.0 - c) + 40.0,
            p[1] * c + kxp[1] * s + k[1] * kp * (1.0 - c) - 12.0,
            p[2] * c + kxp[2] * s + k[2] * kp * (1.0 - c) + 300.0,
        ]
    };
    let moved = Mesh {
        positions: m.positions.iter().map(|&p| rot(p)).collect(),
        ..m.clone()
    };
    let b = curvatures(&moved);
    for v in 0..m.n_vertices() {
        for (x, y) in [(a.k1[v], b.k1[v]), (a.k2[v], b.k2[v])] {
            assert!(
                (x - y).abs() <= 1e-7 * (1.0 + x.abs()),
                "vertex {v}: {x} vs {y}"
            );
        }
    }
}

/// The median shape index of the vertices within `r` mm of `p`, and the
/// nearest vertex's mean curvature.
fn around(m: &Mesh, f: &VertexFeatures, p: [f64; 3], r: f64) -> (f64, f64) {
    let mut near: Vec<usize> = (0..m.n_vertices())
        .filter(|&v| dist(m.positions[v], p) < r)
        .collect();
    let nearest = (0..m.n_vertices())
        .min_by(|&a, &b| dist(m.positions[a], p).total_cmp(&dist(m.positions[b], p)))
        .unwrap();
    if near.is_empty() {
        near.push(nearest);
    }
    let mut si: Vec<f64> = near.iter().map(|&v| f.shape_index[v]).collect();
    si.sort_by(f64::total_cmp);
    (si[si.len() / 2], f.mean[nearest])
}

/// Shape-index categories of Koenderink and van Doorn (1992), on our
/// [0, 1] scale: cap above 7/8, cup below 1/8.
const CAP: f64 = 7.0 / 8.0;
const CUP: f64 = 1.0 / 8.0;

#[test]
fn the_nose_tip_is_a_cap_and_the_inner_eye_corners_are_cups() {
    let s = common::samples();
    let mut cases: Vec<(String, Mesh, [[f64; 3]; 3])> = Vec::new();
    for (mesh, lm) in [
        (
            "meshmonk/DemoFace_10K.obj",
            "meshmonk/DemoFace.landmarks.json",
        ),
        ("menpo3d/james.obj", "menpo3d/james.landmarks.json"),
    ] {
        let m = load(mesh);
        let l = io::landmarks::read(&s.join(lm)).unwrap().landmarks;
        let get = |n| l.get(n).unwrap();
        let pts = [
            get(LandmarkName::Pronasal),
            get(LandmarkName::EndocanthionRight),
            get(LandmarkName::EndocanthionLeft),
        ];
        cases.push((mesh.to_string(), m, pts));
    }
    // The Surrey model's mean face: landmarks are vertex indices.
    let m = load("sfm/sfm_mean.obj");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.join("sfm/sfm_landmarks.json")).unwrap())
            .unwrap();
    let idx = |k: &str| json["vertex_index"][k].as_u64().unwrap() as usize;
    let pts = [
        m.positions[idx("pronasal")],
        m.positions[idx("endocanthion_right")],
        m.positions[idx("endocanthion_left")],
    ];
    cases.push(("sfm/sfm_mean.obj".into(), m, pts));
    for (name, m, [nose, eye_r, eye_l]) in &cases {
        let f = local_features(m, &NormalParams::default()).unwrap();
        let (si, h) = around(m, &f, *nose, 4.0);
        println!("{name}: pronasal SI {si:.3} H {h:.4}");
        assert!(si > CAP, "{name}: nose tip SI {si}");
        assert!(h > 0.0, "{name}: nose tip is convex");
        for (label, p) in [("right", eye_r), ("left", eye_l)] {
            let (si, h) = around(m, &f, *p, 4.0);
            println!("{name}: endocanthion {label} SI {si:.3} H {h:.4}");
            assert!(si < CUP, "{name}: {label} inner eye corner SI {si}");
            assert!(h < 0.0, "{name}: {label} inner eye corner is concave");
        }
        // Outward normals face the viewer at the nose tip: the nose is the
        // most frontal point, so its normal points along the front axis.
        let nearest = (0..m.n_vertices())
            .min_by(|&a, &b| dist(m.positions[a], *nose).total_cmp(&dist(m.positions[b], *nose)))
            .unwrap();
        let centre = m
            .positions
            .iter()
            .fold([0.0; 3], |a, p| [a[0] + p[0], a[1] + p[1], a[2] + p[2]]);
        let centre = scale(centre, 1.0 / m.n_vertices() as f64);
        let out = sub(m.positions[nearest], centre);
        assert!(
            dot(f.normals[nearest], out) > 0.0,
            "{name}: nose normal points inward"
        );
    }
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

fn median(mut v: Vec<f64>) -> f64 {
    facecorpus::stats::upper_median(&mut v)
}

/// Agreement with libigl's `principal_curvature` (quadric fitting on the
/// 2-ring, its smallest neighbourhood) on the real DemoFace scan, over the
/// vertices at least three rings from the border (both estimators are
/// one-sided at the border, in different ways) where libigl's fit
/// succeeded.
///
/// Measured: median |Δk1| 0.0047 /mm and |Δk2| 0.0045 /mm against a
/// median |k| of 0.017 /mm (28 %), Pearson correlation 0.83 (k1) and 0.78
/// (k2). The two estimators differ in support (one ring of face tensors
/// versus a quadric over two rings), and this decimated scan has edges
/// from 0.3 to 69 mm (median 5.5 mm), as long as the features the
/// curvature describes, so they cannot agree much better; the bounds
/// (35 %, 0.75) leave a little room over the measured values and fail on
/// any error of sign, units, ordering or orientation (each of which drives
/// the correlation to zero or below).
#[test]
fn agrees_with_libigl_on_a_real_scan() {
    let m = load("meshmonk/DemoFace_10K.obj");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/demoface_10k_libigl_curvature.csv");
    let text =
        std::fs::read_to_string(&fixture).unwrap_or_else(|e| panic!("{}: {e}", fixture.display()));
    let rows: Vec<[f64; 3]> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("k1"))
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(rows.len(), m.n_vertices(), "fixture and scan disagree");
    let c = curvatures(&m);
    let topo = EdgeTopology::new(m.n_vertices(), &m.triangles);
    let (off, ring) = topo.vertex_rings(false);
    let mut near = topo.boundary_vertices();
    for _ in 0..2 {
        let prev = near.clone();
        for v in 0..m.n_vertices() {
            if ring[off[v] as usize..off[v + 1] as usize]
                .iter()
                .any(|&u| prev[u as usize])
            {
                near[v] = true;
            }
        }
    }
    let keep: Vec<usize> = (0..m.n_vertices())
        .filter(|&v| !near[v] && rows[v][2] == 0.0)
        .collect();
    assert!(keep.len() > 6000, "{} interior vertices", keep.len());
    let pick = |x: &dyn Fn(usize) -> f64| keep.iter().map(|&v| x(v)).collect::<Vec<f64>>();
    let (ours1, ours2) = (pick(&|v| c.k1[v]), pick(&|v| c.k2[v]));
    let (peer1, peer2) = (pick(&|v| rows[v][0]), pick(&|v| rows[v][1]));
    let mad1 = median(
        ours1
            .iter()
            .zip(&peer1)
            .map(|(a, b)| (a - b).abs())
            .collect(),
    );
    let mad2 = median(
        ours2
            .iter()
            .zip(&peer2)
            .map(|(a, b)| (a - b).abs())
            .collect(),
    );
    let scale = median(ours1.iter().chain(&ours2).map(|x| x.abs()).collect());
    let (r1, r2) = (pearson(&ours1, &peer1), pearson(&ours2, &peer2));
    println!(
        "libigl agreement over {} vertices: median |dk1| {mad1:.4} |dk2| {mad2:.4} \
         (median |k| {scale:.4}), Pearson k1 {r1:.3} k2 {r2:.3}",
        keep.len()
    );
    assert!(mad1 < 0.35 * scale && mad2 < 0.35 * scale);
    assert!(r1 > 0.75 && r2 > 0.75);
}

#[test]
fn area_and_angle_weights_are_available_and_close_on_fine_spheres() {
    // The other weightings are not exact on a sphere; they stay within a
    // few percent, which is why Max's is the default.
    let m = primitives::icosphere(5, 1.0);
    for (w, bound) in [
        (NormalWeighting::Area, 0.08),
        (NormalWeighting::Angle, 0.04),
    ] {
        let n = vertex_normals(&m.positions, &m.triangles, w);
        let c = principal_curvatures(&m.positions, &m.triangles, &n.normals);
        let worst =
            c.k1.iter()
                .chain(&c.k2)
                .map(|k| (k - 1.0).abs())
                .fold(0.0, f64::max);
        assert!(worst < bound && worst > 1e-3, "{w:?}: {worst}");
    }
}
