//! Bad input: zero-area and repeated-vertex triangles, isolated vertices,
//! non-manifold edges, coincident vertices, meshes without area and
//! non-finite coordinates. Every feature is finite, or the call fails with
//! a message that says what is wrong; nothing is NaN.

use facecorpus::geometry::features::{compute_features, FeatureParams, VertexFeatures};
use facecorpus::geometry::primitives;
use facecorpus::geometry::spikes::{despike, DespikeParams, SpikeRule};
use facecorpus::mesh::Mesh;

fn all_finite(f: &VertexFeatures) -> bool {
    let flat = |v: &[[f64; 3]]| v.iter().flatten().all(|x| x.is_finite());
    let lin = |v: &[f64]| v.iter().all(|x| x.is_finite());
    flat(&f.normals)
        && flat(&f.dir1)
        && flat(&f.dir2)
        && lin(&f.k1)
        && lin(&f.k2)
        && lin(&f.gaussian)
        && lin(&f.mean)
        && lin(&f.shape_index)
        && lin(&f.eigenvalues)
        && f.hks
            .as_ref()
            .is_none_or(|h| lin(&h.values) && lin(&h.times))
        && f.hsv.as_ref().is_none_or(|c| flat(c))
}

/// A 30 × 30 height field (900 vertices: the iterative eigensolver).
fn base() -> Mesh {
    primitives::height_field(30, 30, 15.0, |x, z| 0.02 * (x * x - 0.5 * z * z))
}

fn with_zero_area_triangle() -> Mesh {
    // Put vertex (10, 10) on the segment between (9, 10) and (11, 10):
    // no triangle has all three, so add the collinear triangle, and a
    // second grid triangle at (10, 10) becomes a sliver.
    let mut m = base();
    let id = |i: usize, j: usize| (j * 30 + i) as u32;
    let (a, b) = (
        m.positions[id(9, 10) as usize],
        m.positions[id(11, 10) as usize],
    );
    m.positions[id(10, 10) as usize] = [
        0.5 * (a[0] + b[0]),
        0.5 * (a[1] + b[1]),
        0.5 * (a[2] + b[2]),
    ];
    m.triangles.push([id(9, 10), id(10, 10), id(11, 10)]);
    m
}

fn with_repeated_vertex_triangle() -> Mesh {
    let mut m = base();
    m.triangles.push([5, 5, 40]);
    m.triangles.push([7, 7, 7]);
    m
}

fn with_isolated_vertices() -> Mesh {
    let mut m = base();
    m.positions.push([100.0, 100.0, 100.0]);
    m.positions.insert(0, [-50.0, 0.0, 0.0]);
    for t in &mut m.triangles {
        *t = t.map(|i| i + 1);
    }
    m
}

fn with_non_manifold_edge() -> Mesh {
    // A fin: a third triangle on an interior edge, sticking out along +y.
    let mut m = base();
    let (a, b) = (m.triangles[100][0], m.triangles[100][1]);
    let (p, q) = (m.positions[a as usize], m.positions[b as usize]);
    m.positions.push([
        0.5 * (p[0] + q[0]),
        0.5 * (p[1] + q[1]) + 3.0,
        0.5 * (p[2] + q[2]),
    ]);
    let c = m.positions.len() as u32 - 1;
    m.triangles.push([a, b, c]);
    m
}

fn with_coincident_vertices() -> Mesh {
    // Vertex 31 duplicated: the copy replaces it in half of its triangles,
    // and one triangle gets both (a zero-length edge, zero area).
    let mut m = base();
    m.positions.push(m.positions[31]);
    let dup = m.positions.len() as u32 - 1;
    let mut k = 0;
    for t in &mut m.triangles {
        if let Some(s) = t.iter_mut().find(|i| **i == 31) {
            if k % 2 == 0 {
                *s = dup;
            }
            k += 1;
        }
    }
    m.triangles.push([31, dup, 32]);
    m
}

fn tiny_degenerate() -> Mesh {
    // Four points, one zero-area triangle and one good one: the dense path.
    Mesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        vec![[0, 1, 2], [0, 1, 3]],
    )
}

#[test]
fn damaged_meshes_give_finite_features() {
    let cases = [
        ("zero-area triangle", with_zero_area_triangle()),
        ("repeated-vertex triangles", with_repeated_vertex_triangle()),
        ("isolated vertices", with_isolated_vertices()),
        ("non-manifold edge", with_non_manifold_edge()),
        ("coincident vertices", with_coincident_vertices()),
        ("tiny, partly degenerate", tiny_degenerate()),
    ];
    for (name, m) in cases {
        let f = compute_features(&m, &FeatureParams::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(all_finite(&f), "{name}: a feature is not finite");
        assert_eq!(f.k1.len(), m.n_vertices(), "{name}");
        let h = f.hks.as_ref().unwrap();
        assert_eq!(h.values.len(), m.n_vertices() * h.times.len(), "{name}");
        println!("{name}: {:?}", f.report);
        for rule in [SpikeRule::Local, SpikeRule::Curvature] {
            let mut d = m.clone();
            despike(
                &mut d,
                &DespikeParams {
                    rule,
                    ..DespikeParams::default()
                },
            );
            assert!(
                d.positions.iter().flatten().all(|x| x.is_finite()),
                "{name}: despike ({rule:?})"
            );
        }
    }
    // What the report says about them.
    let f = compute_features(&with_isolated_vertices(), &FeatureParams::default()).unwrap();
    assert_eq!(f.report.isolated_vertices, 2);
    assert_eq!(f.report.undefined_normals, 2);
    assert_eq!(f.normals[0], [0.0; 3]);
    assert!(f.hks.as_ref().unwrap().vertex(0).iter().all(|&x| x == 0.0));
    let f = compute_features(&with_non_manifold_edge(), &FeatureParams::default()).unwrap();
    assert_eq!(f.report.non_manifold_edges, 1);
    let f = compute_features(&with_zero_area_triangle(), &FeatureParams::default()).unwrap();
    assert!(f.report.mollify_delta > 0.0);
}

#[test]
fn meshes_that_cannot_be_processed_fail_with_a_clear_message() {
    let p = FeatureParams::default();
    // No triangles at all.
    let e = compute_features(&Mesh::new(vec![[0.0; 3]; 4], vec![]), &p).unwrap_err();
    assert!(e.to_string().contains("no triangle with area"), "{e}");
    // Every triangle collapsed to a point.
    let e = compute_features(&Mesh::new(vec![[1.0; 3]; 3], vec![[0, 1, 2]]), &p).unwrap_err();
    assert!(e.to_string().contains("zero size"), "{e}");
    // A non-finite coordinate.
    let mut m = base();
    m.positions[17][1] = f64::NAN;
    let e = compute_features(&m, &p).unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
    // An index out of range.
    let mut m = base();
    m.triangles.push([0, 1, 5000]);
    let e = compute_features(&m, &p).unwrap_err();
    assert!(e.to_string().contains("refers to a vertex"), "{e}");
    // A single triangle: three modes, solved densely.
    let m = Mesh::new(
        vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]],
        vec![[0, 1, 2]],
    );
    let f = compute_features(&m, &p).unwrap();
    assert!(all_finite(&f));
    // Disjoint triangles: every computed eigenvalue is zero.
    let m = Mesh::new(
        vec![
            [0., 0., 0.],
            [1., 0., 0.],
            [0., 1., 0.],
            [5., 0., 0.],
            [6., 0., 0.],
            [5., 1., 0.],
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    );
    let small = FeatureParams {
        hks: facecorpus::geometry::hks::HksParams {
            eigenpairs: 2,
            ..Default::default()
        },
        ..FeatureParams::default()
    };
    let e = compute_features(&m, &small).unwrap_err();
    assert!(e.to_string().contains("no non-zero eigenvalue"), "{e}");
}
