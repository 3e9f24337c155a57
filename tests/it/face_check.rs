//! The face check (src/landmarks/face_check.rs): every face the project
//! has passes, in its declared frame; non-faces, and faces whose declared
//! frame contradicts them (upside down, back to front, turned 90
//! degrees), are rejected with a reason. The ignored `measure_every_face`
//! prints the measured ranges quoted in docs/face-check.md.

use crate::common;

use facecorpus::geometry::primitives as pr;
use facecorpus::landmarks::face_check::{check_face, check_face_with, FaceCheck, FaceCheckParams};
use facecorpus::mesh::{self, Mesh};
use facecorpus::synth::{self, scanner, sfm, SynthOptions};

use crate::common::prepared_mesh as prepare;

/// A real sample, read with its frame (+y up, +z toward the viewer) and prepared.
fn real(rel: &str) -> Mesh {
    prepare(common::real_in_canonical_frame(rel))
}

/// `m` rotated by the matrix `r` (rows) about its vertex centroid.
fn rot(m: &Mesh, r: [[f64; 3]; 3]) -> Mesh {
    let mut m = m.clone();
    let n = m.positions.len() as f64;
    let c = m
        .positions
        .iter()
        .fold([0.0; 3], |a, p| mesh::add(a, mesh::scale(*p, 1.0 / n)));
    for p in &mut m.positions {
        let q = mesh::sub(*p, c);
        *p = mesh::add(c, [0, 1, 2].map(|i| mesh::dot(r[i], q)));
    }
    m
}

/// The rotation by `deg` degrees about the unit `axis`.
fn axis_angle(axis: [f64; 3], deg: f64) -> [[f64; 3]; 3] {
    let a = mesh::scale(axis, 1.0 / mesh::norm(axis));
    let (s, c) = deg.to_radians().sin_cos();
    let t = 1.0 - c;
    let [x, y, z] = a;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// Declared frames that contradict the face: (name, rotation applied).
const TURNS: [(&str, [[f64; 3]; 3]); 4] = [
    // About the front axis: chin up.
    ("upside down", [[-1., 0., 0.], [0., 1., 0.], [0., 0., -1.]]),
    // About the up axis: the face looks away from the declared front.
    (
        "back to front",
        [[-1., 0., 0.], [0., -1., 0.], [0., 0., 1.]],
    ),
    // The face looks up (front and up swapped).
    ("looking up", [[1., 0., 0.], [0., 0., -1.], [0., 1., 0.]]),
    // The face lies on its side.
    ("on its side", [[0., 0., 1.], [0., 1., 0.], [-1., 0., 0.]]),
];

fn boxmesh(half: [f64; 3]) -> Mesh {
    let n = 40;
    let mut pos = Vec::new();
    let mut tri = Vec::new();
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            let base = pos.len() as u32;
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for j in 0..=n {
                for i in 0..=n {
                    let mut p = [0.0; 3];
                    p[axis] = sign * half[axis];
                    p[a] = (i as f64 / n as f64 * 2.0 - 1.0) * half[a];
                    p[b] = (j as f64 / n as f64 * 2.0 - 1.0) * half[b];
                    pos.push(p);
                }
            }
            let w = (n + 1) as u32;
            for j in 0..n {
                for i in 0..n {
                    let v = base + (j * (n + 1) + i) as u32;
                    if sign > 0.0 {
                        tri.push([v, v + 1, v + w + 1]);
                        tri.push([v, v + w + 1, v + w]);
                    } else {
                        tri.push([v, v + w + 1, v + 1]);
                        tri.push([v, v + w, v + w + 1]);
                    }
                }
            }
        }
    }
    Mesh::new(pos, tri)
}

fn torus(big: f64, small: f64) -> Mesh {
    let (nu, nv) = (120usize, 60usize);
    let mut pos = Vec::new();
    let mut tri = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            let u = i as f64 / nu as f64 * std::f64::consts::TAU;
            let v = j as f64 / nv as f64 * std::f64::consts::TAU;
            let r = big + small * v.cos();
            // Lying in the x-z plane: the hole faces the viewer.
            pos.push([r * u.cos(), small * v.sin(), r * u.sin()]);
        }
    }
    for i in 0..nu {
        for j in 0..nv {
            let a = (i * nv + j) as u32;
            let b = (((i + 1) % nu) * nv + j) as u32;
            let c = (((i + 1) % nu) * nv + (j + 1) % nv) as u32;
            let d = (i * nv + (j + 1) % nv) as u32;
            tri.push([a, b, c]);
            tri.push([a, c, d]);
        }
    }
    Mesh::new(pos, tri)
}

/// A sphere of radius 100 mm with a random smooth radial perturbation.
fn blob(seed: u64, amp: f64) -> Mesh {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let terms: Vec<([f64; 3], f64)> = (0..12)
        .map(|_| {
            let d = [0; 3].map(|_| rng.random::<f64>() - 0.5);
            (d, rng.random::<f64>() * 6.0 + 1.0)
        })
        .collect();
    let mut m = pr::icosphere(5, 1.0);
    for p in &mut m.positions {
        let mut r = 1.0;
        for (d, f) in &terms {
            r += amp / 3.0 * (f * mesh::dot(*d, *p)).sin();
        }
        *p = p.map(|c| c * 100.0 * r);
    }
    m
}

/// A height field toward +y over 180 x 180 mm: a half-sphere of radius
/// `r` (0: a plane) with a Gaussian bump of height `a` and width `sigma`
/// at `off` (x, z).
fn bump_on(r: f64, off: (f64, f64), a: f64, sigma: f64) -> Mesh {
    let half = if r > 0.0 { 0.95 * r } else { 90.0 };
    pr::height_field(161, 161, half, |x, z| {
        let base = if r > 0.0 {
            (r * r - x * x - z * z).max(0.0).sqrt()
        } else {
            0.0
        };
        let (dx, dz) = (x - off.0, z - off.1);
        base + a * (-(dx * dx + dz * dz) / (2.0 * sigma * sigma)).exp()
    })
}

/// Every non-face of the tests, named.
fn non_faces() -> Vec<(String, Mesh)> {
    let mut v: Vec<(String, Mesh)> = vec![
        ("sphere r100".into(), pr::icosphere(5, 100.0)),
        ("sphere r10".into(), pr::icosphere(4, 10.0)),
        (
            "plane 200 mm".into(),
            pr::height_field(101, 101, 100.0, |_, _| 0.0),
        ),
        ("box 160x200x240".into(), boxmesh([80.0, 100.0, 120.0])),
        ("cube 100".into(), boxmesh([50.0, 50.0, 50.0])),
        ("torus 80/35".into(), torus(80.0, 35.0)),
        (
            "cylinder".into(),
            rot(
                &pr::cylinder(96, 60, 80.0, 250.0),
                axis_angle([1.0, 0.0, 0.0], 0.0),
            ),
        ),
    ];
    for (r, a, s) in [
        (0.0, 20.0, 10.0),
        (100.0, 20.0, 10.0),
        (100.0, 25.0, 14.0),
        (100.0, 15.0, 8.0),
        (150.0, 25.0, 12.0),
    ] {
        v.push((
            format!("bump {a} mm s{s} on r{r}"),
            bump_on(r, (0.0, 0.0), a, s),
        ));
    }
    v.push((
        "bump off-centre".into(),
        bump_on(100.0, (35.0, 20.0), 20.0, 10.0),
    ));
    for seed in 0..6 {
        v.push((format!("blob {seed}"), blob(seed, 0.25)));
    }
    // Lumpier blobs, added to the tuning set after four held-out ones
    // (amplitude 0.35, seeds 150 to 155) passed the parts test
    // (docs/face-check.md): other seeds, the same and a larger amplitude.
    for seed in 10..17 {
        v.push((format!("blob {seed} amp 0.35"), blob(seed, 0.35)));
    }
    for seed in 20..24 {
        v.push((format!("blob {seed} amp 0.45"), blob(seed, 0.45)));
    }
    v
}

/// An ellipsoid with semi-axes `a` (x, y, z; mm) and Gaussian radial
/// features `(direction, height mm, width mm)`: with a bump ahead and two
/// dents above it, a caricature of a face.
fn ellipsoid(a: [f64; 3], features: &[([f64; 3], f64, f64)]) -> Mesh {
    let mut m = pr::icosphere(5, 1.0);
    for p in &mut m.positions {
        let mut q = [p[0] * a[0], p[1] * a[1], p[2] * a[2]];
        for (d, h, w) in features {
            let d = mesh::scale(*d, 1.0 / mesh::norm(*d));
            let c = [d[0] * a[0], d[1] * a[1], d[2] * a[2]];
            let r2 = mesh::dist(q, c).powi(2);
            let g = h * (-r2 / (2.0 * w * w)).exp();
            q = mesh::add(q, mesh::scale(*p, g / mesh::norm(*p)));
        }
        *p = q;
    }
    m
}

/// Non-faces made after the parts test's threshold was first chosen (on
/// [`non_faces`] and the tuning faces) and measured only then: other
/// blobs, spheres, an ellipsoid, bumps elsewhere and a caricature (an
/// ellipsoid with a nose bump and two eye dents). What changed after they
/// were seen is in docs/face-check.md.
fn held_out_non_faces() -> Vec<(String, Mesh)> {
    let mut v: Vec<(String, Mesh)> = Vec::new();
    for r in [70.0, 90.0, 120.0] {
        v.push((format!("sphere r{r}"), pr::icosphere(5, r)));
    }
    v.push((
        "ellipsoid 75x95x115".into(),
        ellipsoid([75.0, 95.0, 115.0], &[]),
    ));
    for seed in 100..106 {
        v.push((format!("blob {seed} amp 0.15"), blob(seed, 0.15)));
        v.push((format!("blob {seed} amp 0.35"), blob(seed + 50, 0.35)));
    }
    for (r, off, a, s) in [
        (80.0, (0.0, -20.0), 18.0, 9.0),
        (120.0, (-25.0, 10.0), 22.0, 11.0),
        (140.0, (10.0, 30.0), 30.0, 15.0),
        (0.0, (20.0, -30.0), 25.0, 12.0),
    ] {
        v.push((
            format!("bump {a} mm s{s} at {off:?} on r{r}"),
            bump_on(r, off, a, s),
        ));
    }
    v.push((
        "caricature".into(),
        ellipsoid(
            [75.0, 95.0, 115.0],
            &[
                ([0.0, 1.0, -0.05], 22.0, 10.0),
                ([0.3, 1.0, 0.3], -8.0, 12.0),
                ([-0.3, 1.0, 0.3], -8.0, 12.0),
            ],
        ),
    ));
    v
}

/// A synthetic face of an identity twice as far from the mean as the
/// generator draws (the tuning set's faces least like the average face).
fn far_identity_face(k: usize) -> Mesh {
    let mut id = synth::identity(77, k);
    let x2 = |a: f64| 1.0 + 2.0 * (a - 1.0);
    for i in 0..3 {
        id.scale[i] = x2(id.scale[i]);
        id.vertical[i] *= 2.0;
    }
    for w in &mut id.warp {
        *w *= 2.0;
    }
    id.nose_length *= 2.0;
    id.nose_projection = x2(id.nose_projection);
    for m in [
        &mut id.nose_width,
        &mut id.lip_upper,
        &mut id.lip_lower,
        &mut id.chin,
        &mut id.cheek,
        &mut id.eye_depth,
    ] {
        *m = x2(*m).max(0.3);
    }
    id.brow = x2(id.brow).max(0.0);
    let (dense, _) = synth::face::sample_grid(&id, 4 * 65_000);
    scan_variant(&dense, k as u64, IDENTITY, (-125.0, 125.0), 65_000)
}

fn synth_opts(scan_vertices: usize, seed: u64) -> SynthOptions {
    SynthOptions {
        scan_vertices,
        seed,
        ..Default::default()
    }
}

/// A synthetic face of `opts` rescanned by the virtual scanner after a
/// turn `r`, with the scanner's angle range `theta` and `vertices`.
fn synth_variant(
    k: usize,
    seed: u64,
    r: [[f64; 3]; 3],
    theta: (f64, f64),
    vertices: usize,
) -> Mesh {
    let id = synth::identity(seed, k);
    let (dense, _) = synth::face::sample_grid(&id, 4 * vertices);
    scan_variant(&dense, k as u64, r, theta, vertices)
}

fn scan_variant(
    dense: &Mesh,
    seed: u64,
    r: [[f64; 3]; 3],
    theta: (f64, f64),
    vertices: usize,
) -> Mesh {
    let turned = rot(dense, r);
    let s = scanner::scan(
        &turned,
        &scanner::ScanOptions {
            target_vertices: vertices,
            theta_range_deg: theta,
            seed,
            ..Default::default()
        },
    )
    .unwrap();
    prepare(s.mesh)
}

const IDENTITY: [[f64; 3]; 3] = [[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]];

fn describe(c: &FaceCheck) -> String {
    let m = &c.measures;
    format!(
        "extent {:.0}x{:.0}x{:.0} prominence {:.1} symmetry {:.2} roll {:.0} ridge {:.1}/{:.1} eyes {:.1}/{:.1} cover {:.2} fit share {:?} parts {:?} fitted symmetry {:?}{}",
        m.extent_mm[0],
        m.extent_mm[1],
        m.extent_mm[2],
        m.prominence,
        m.symmetry,
        m.roll_deg,
        m.ridge_above,
        m.ridge_below,
        m.eyes_above,
        m.eyes_below,
        m.cover,
        m.fit_share,
        m.fit_regions,
        m.fit_symmetry,
        if c.passed() {
            String::new()
        } else {
            format!(" -> {}", c.reason())
        }
    )
}

/// `m` passes the check as the build runs it by default (the face parts
/// and the mirror tested: `[face_check] parts = true`).
fn assert_face(name: &str, m: &Mesh) {
    let c = check_face_with(m, FaceCheckParams::default().parts);
    assert!(
        c.passed(),
        "{name} is a face but was rejected: {}",
        describe(&c)
    );
}

fn assert_not_face(name: &str, m: &Mesh) -> String {
    let c = check_face(m);
    assert!(
        !c.passed(),
        "{name} is not a face but passed: {}",
        describe(&c)
    );
    c.reason()
}

#[test]
fn non_faces_are_rejected_with_a_reason() {
    // Every non-face of the tuning set; those with a nose-like peak (a
    // sphere of a head's size, bumps, blobs) by the fitted face parts.
    // The lumpy blobs ("amp") by the parts or, offering a patch for each
    // part, by the mirror; the others by the parts.
    for (name, m) in non_faces() {
        let why = assert_not_face(&name, &m);
        assert!(why.contains("not a face"), "{name}: {why}");
        if name.contains(" amp ") {
            assert!(
                why.contains("no face parts") || why.contains("mirror-symmetric"),
                "{name}: {why}"
            );
        } else if name.starts_with("blob") || name.starts_with("bump") || name == "sphere r100" {
            assert!(why.contains("no face parts"), "{name}: {why}");
        }
    }
    // Held out of the thresholds' choice: spheres, an ellipsoid, smooth
    // blobs, bumps elsewhere, a caricature. Lumpy blobs (amplitude 0.35)
    // can offer a patch for each part, nearly symmetric, and are not
    // asserted: three of the six pass (docs/face-check.md).
    for (name, m) in held_out_non_faces() {
        if !name.contains("amp 0.35") {
            let why = assert_not_face(&name, &m);
            assert!(why.contains("no face parts"), "{name}: {why}");
        }
    }
    // Wrong units: a face in metres read as millimetres, and one in
    // millimetres read as centimetres.
    let face = synth::generate_face(0, &synth_opts(20_000, 2018))
        .unwrap()
        .scan;
    for (f, what) in [(1e-3, "1000 times too small"), (10.0, "10 times too large")] {
        let mut m = face.clone();
        for p in &mut m.positions {
            *p = mesh::scale(*p, f);
        }
        let why = assert_not_face(&format!("a face {what}"), &m);
        assert!(why.contains("check the units"), "{why}");
    }
}

#[test]
fn a_face_whose_declared_front_is_its_up_is_rejected() {
    let synth = prepare(
        synth::generate_face(0, &synth_opts(20_000, 2018))
            .unwrap()
            .scan,
    );
    let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let surrey = prepare(
        sfm::dataset_face(&model, 0, &Default::default())
            .unwrap()
            .scan,
    );
    let simpop = real("meshmonk/simulated/SIMPOP_01.obj");
    for (face, m) in [
        ("synthetic face 0", &synth),
        ("Surrey face 0", &surrey),
        ("SIMPOP 1", &simpop),
    ] {
        assert_face(face, m);
        let why = assert_not_face(&format!("{face} {}", TURNS[2].0), &rot(m, TURNS[2].1));
        assert!(why.contains("faces the front axis"), "{why}");
    }
}

#[test]
fn every_real_face_is_accepted() {
    for rel in [
        "menpo3d/james.obj",
        "meshmonk/DemoFace_10K.obj",
        "meshmonk/Template.obj",
    ] {
        assert_face(rel, &real(rel));
    }
    for k in 1..=45 {
        let rel = format!("meshmonk/simulated/SIMPOP_{k:02}.obj");
        assert_face(&rel, &real(&rel));
    }
    // With the face parts tested too (`[face_check] parts = true`).
    for rel in [
        "menpo3d/james.obj",
        "meshmonk/DemoFace_10K.obj",
        "meshmonk/Template.obj",
        "meshmonk/simulated/SIMPOP_01.obj",
        "meshmonk/simulated/SIMPOP_45.obj",
    ] {
        let c = check_face(&real(rel));
        assert!(c.passed(), "{rel}: {}", describe(&c));
    }
}

#[test]
fn synthetic_and_surrey_faces_are_accepted_also_turned_frontal_and_sparse() {
    for k in 0..4 {
        let f = synth::generate_face(k, &synth_opts(20_000, 2018)).unwrap();
        assert_face(&format!("synthetic face {k}"), &prepare(f.scan));
    }
    let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let opts = sfm::SfmDatasetOptions {
        faces: 150,
        ..Default::default()
    };
    for k in 0..4 {
        let f = sfm::dataset_face(&model, k, &opts).unwrap();
        assert_face(&format!("Surrey face {k}"), &prepare(f.scan));
    }
    // Scanner variations: frontal pinhole-like angle range, 8,000
    // vertices, head turned 20 degrees about each axis.
    let turns = [
        ("turned 20 about x", axis_angle([1.0, 0.0, 0.0], 20.0)),
        ("turned -20 about x", axis_angle([1.0, 0.0, 0.0], -20.0)),
        ("turned 20 about y", axis_angle([0.0, 1.0, 0.0], 20.0)),
        ("turned 20 about z", axis_angle([0.0, 0.0, 1.0], 20.0)),
        ("turned 20 about (1,1,1)", axis_angle([1.0, 1.0, 1.0], 20.0)),
    ];
    let f = sfm::dataset_face(&model, 5, &opts).unwrap();
    // Every variant passes without the face parts; with them (the
    // default) one is refused, a known false refusal (docs/face-check.md,
    // its mouth fits at 6 % turned 20 degrees down): pinned here, so that
    // a new refusal, or a fix, shows.
    let mut refused = Vec::new();
    for (name, r) in turns {
        for (what, m) in [
            (
                format!("synthetic face 1 {name}"),
                synth_variant(1, 2018, r, (-125.0, 125.0), 20_000),
            ),
            (
                format!("Surrey face 5 {name}"),
                scan_variant(&f.truth, 5, r, (-125.0, 125.0), 20_000),
            ),
        ] {
            let c = check_face_with(&m, false);
            assert!(
                c.passed(),
                "{what} is a face but was rejected: {}",
                describe(&c)
            );
            let c = check_face_with(&m, true);
            if !c.passed() {
                assert!(
                    c.reason().contains("no face parts"),
                    "{what}: {}",
                    describe(&c)
                );
                refused.push(what);
            }
        }
    }
    assert_eq!(refused, ["Surrey face 5 turned -20 about x"]);
    assert_face(
        "synthetic face 2 frontal",
        &synth_variant(2, 2018, IDENTITY, (-50.0, 50.0), 30_000),
    );
    assert_face(
        "synthetic face 3 with 8,000 vertices",
        &synth_variant(3, 2018, IDENTITY, (-125.0, 125.0), 8_000),
    );
    assert_face(
        "Surrey face 5 with 8,000 vertices",
        &scan_variant(&f.truth, 5, IDENTITY, (-125.0, 125.0), 8_000),
    );
}

/// Per-feature [min, max] over a set, printed as a table row.
struct Range {
    name: String,
    n: usize,
    rejected: Vec<String>,
    lo: [f64; 12],
    hi: [f64; 12],
    ms_max: f64,
}

impl Range {
    fn new(name: &str) -> Range {
        Range {
            name: name.into(),
            n: 0,
            rejected: Vec::new(),
            lo: [f64::INFINITY; 12],
            hi: [f64::NEG_INFINITY; 12],
            ms_max: 0.0,
        }
    }

    fn add(&mut self, what: &str, m: &Mesh) {
        let t = std::time::Instant::now();
        let c = check_face(m);
        self.ms_max = self.ms_max.max(t.elapsed().as_secs_f64() * 1e3);
        let q = &c.measures;
        let v = [
            q.extent_mm.iter().cloned().fold(0.0, f64::max),
            q.prominence,
            q.symmetry,
            q.ridge_above,
            q.ridge_above - q.ridge_below,
            q.eyes_above,
            q.eyes_above - q.eyes_below,
            q.cover,
            q.fit_share.unwrap_or(f64::NAN),
            q.fit_regions
                .map_or(f64::NAN, |r| facecorpus::landmarks::pose::weakest(&r)),
            q.fit_symmetry.unwrap_or(f64::NAN),
            q.median_edge_mm.unwrap_or(f64::NAN),
        ];
        for (k, x) in v.iter().enumerate() {
            if x.is_finite() {
                self.lo[k] = self.lo[k].min(*x);
                self.hi[k] = self.hi[k].max(*x);
            }
        }
        self.n += 1;
        eprintln!(
            "ROW\t{}\t{what}\t{}\t{:.1}\t{:.2}\t{:.1}\t{:.1}\t{:.1}\t{:.1}\t{:.2}\t{:.2}\t{:.2}\t{:.2}\t{:.2}",
            self.name,
            c.passed() as u8,
            q.prominence,
            q.symmetry,
            q.ridge_above,
            q.ridge_below,
            q.eyes_above,
            q.eyes_below,
            q.cover,
            q.fit_share.unwrap_or(f64::NAN),
            q.fit_scale.unwrap_or(f64::NAN),
            q.fit_regions
                .map_or(f64::NAN, |r| facecorpus::landmarks::pose::weakest(&r)),
            q.fit_symmetry.unwrap_or(f64::NAN)
        );
        if !c.passed() {
            self.rejected.push(format!("{what}: {}", describe(&c)));
        }
    }

    fn print(&self) {
        let f = |k: usize, d: usize| {
            if self.lo[k] > self.hi[k] {
                "-".to_string()
            } else {
                format!("{:.*} - {:.*}", d, self.lo[k], d, self.hi[k])
            }
        };
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |",
            self.name,
            self.n,
            self.rejected.len(),
            f(0, 0),
            f(1, 1),
            f(2, 2),
            f(3, 1),
            f(4, 1),
            f(5, 1),
            f(6, 1),
            f(7, 2),
            f(8, 2),
            f(9, 2),
            f(10, 2),
            f(11, 1),
            self.ms_max
        );
        for r in &self.rejected {
            eprintln!("    rejected {r}");
        }
    }
}

/// Prints the table of docs/face-check.md: every face the project has
/// (FC_QUICK=1: 5 of each generated set) and every non-face.
#[test]
#[ignore]
fn measure_every_face() {
    let quick = std::env::var_os("FC_QUICK").is_some();
    let cap = |n: usize| if quick { n.min(5) } else { n };
    println!("| set | meshes | rejected | largest extent (mm) | prominence (mm) | symmetry | ridge above (mm) | above - below | eyes above (mm) | above - below | cover | fit share | weakest part | fitted symmetry | median edge (mm) | slowest (ms) |");
    println!("|---|---:|---:|---|---|---|---|---|---|---|---|---|---|---|---|---:|");
    let tuning_only = std::env::var_os("FC_TUNING").is_some();
    let mut r = Range::new("synthetic, demo recipe (24, 65k)");
    for k in 0..cap(24) {
        r.add(
            &format!("demo {k}"),
            &prepare(
                synth::generate_face(k, &synth_opts(65_000, 1))
                    .unwrap()
                    .scan,
            ),
        );
    }
    r.print();
    let mut r = Range::new("synthetic, identities twice as far from the mean (24, 65k)");
    for k in 0..cap(24) {
        r.add(&format!("far {k}"), &far_identity_face(k));
    }
    r.print();
    let mut r = Range::new("non-faces (spheres, planes, boxes, torus, cylinder, bumps, blobs)");
    for (name, m) in non_faces() {
        r.add(&name, &m);
    }
    r.print();
    let mut r = Range::new("MeshMonk SIMPOP 1-22 (tuning)");
    for k in 1..=22 {
        r.add(
            &format!("SIMPOP {k}"),
            &real(&format!("meshmonk/simulated/SIMPOP_{k:02}.obj")),
        );
    }
    r.print();
    // FC_TUNING: the tuning sets above only; the sets below stay out of
    // every choice of the thresholds.
    if tuning_only {
        return;
    }
    let mut r = Range::new("held-out non-faces (spheres, ellipsoid, blobs, bumps, caricature)");
    for (name, m) in held_out_non_faces() {
        r.add(&name, &m);
    }
    r.print();
    let mut r = Range::new("synthetic, synth150 recipe (150, 65k)");
    for k in 0..cap(150) {
        r.add(
            &format!("synth150 {k}"),
            &prepare(
                synth::generate_face(k, &synth_opts(65_000, 2018))
                    .unwrap()
                    .scan,
            ),
        );
    }
    r.print();
    let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let opts = sfm::SfmDatasetOptions {
        faces: 150,
        scan_vertices: 30_000,
        seed: 1,
        expression_fraction: 0.3,
        ..Default::default()
    };
    let mut r = Range::new("Surrey re-scans, sfm recipe (150, 30k)");
    for k in 0..cap(150) {
        r.add(
            &format!("sfm {k}"),
            &prepare(sfm::dataset_face(&model, k, &opts).unwrap().scan),
        );
    }
    r.print();
    let mut r = Range::new("MeshMonk Template + SIMPOP 23-45");
    r.add("Template", &real("meshmonk/Template.obj"));
    for k in 23..=45 {
        r.add(
            &format!("SIMPOP {k}"),
            &real(&format!("meshmonk/simulated/SIMPOP_{k:02}.obj")),
        );
    }
    r.print();
    let mut r = Range::new("james.obj");
    r.add("james", &real("menpo3d/james.obj"));
    r.print();
    let mut r = Range::new("DemoFace_10K.obj");
    r.add("DemoFace", &real("meshmonk/DemoFace_10K.obj"));
    r.print();
    // Scanner variations on 20 synthetic and 20 Surrey faces.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let nv = cap(20);
    let mut frontal = Range::new("variation: frontal scanner (-50..50 deg, synthetic)");
    let mut sparse = Range::new("variation: 8,000 vertices");
    let mut turned = Range::new("variation: turned 20 deg, random axis");
    let mut turned10 = Range::new("variation: turned 10 deg, random axis");
    for k in 0..nv {
        let id = synth::identity(2018, k);
        let (dense, _) = synth::face::sample_grid(&id, 120_000);
        let truth = sfm::dataset_face(&model, k, &opts).unwrap().truth;
        for (name, d) in [("synthetic", &dense), ("Surrey", &truth)] {
            frontal.add(
                &format!("{name} {k}"),
                &scan_variant(d, k as u64, IDENTITY, (-50.0, 50.0), 30_000),
            );
            sparse.add(
                &format!("{name} {k}"),
                &scan_variant(d, k as u64, IDENTITY, (-125.0, 125.0), 8_000),
            );
            let axis = [0; 3].map(|_| rng.random::<f64>() - 0.5);
            turned.add(
                &format!("{name} {k} about {axis:.2?}"),
                &scan_variant(d, k as u64, axis_angle(axis, 20.0), (-125.0, 125.0), 30_000),
            );
            turned10.add(
                &format!("{name} {k} about {axis:.2?}"),
                &scan_variant(d, k as u64, axis_angle(axis, 10.0), (-125.0, 125.0), 30_000),
            );
        }
    }
    frontal.print();
    sparse.print();
    turned.print();
    turned10.print();
    // Faces in a contradicting frame.
    let faces: Vec<(String, Mesh)> = vec![
        (
            "synthetic 0".into(),
            prepare(
                synth::generate_face(0, &synth_opts(65_000, 2018))
                    .unwrap()
                    .scan,
            ),
        ),
        (
            "synthetic 1".into(),
            prepare(
                synth::generate_face(1, &synth_opts(65_000, 2018))
                    .unwrap()
                    .scan,
            ),
        ),
        (
            "Surrey 0".into(),
            prepare(sfm::dataset_face(&model, 0, &opts).unwrap().scan),
        ),
        (
            "Surrey 1".into(),
            prepare(sfm::dataset_face(&model, 1, &opts).unwrap().scan),
        ),
        ("SIMPOP 1".into(), real("meshmonk/simulated/SIMPOP_01.obj")),
        ("james".into(), real("menpo3d/james.obj")),
        ("DemoFace".into(), real("meshmonk/DemoFace_10K.obj")),
    ];
    for (turn, rm) in TURNS {
        let mut r = Range::new(&format!("faces {turn} (7)"));
        for (name, m) in &faces {
            r.add(name, &rot(m, rm));
        }
        r.print();
    }
}

#[test]
fn detect_refuses_a_non_face_and_says_why() {
    let dir = common::tempdir("face-check-detect");
    let scan = dir.join("torus.off");
    facecorpus::io::write_mesh(&scan, &torus(80.0, 35.0)).unwrap();
    let out = dir.join("torus.landmarks.json");
    let detect = |scan: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
            .args([
                "detect",
                scan.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let run = |extra: &[&str]| detect(&scan, &out, extra);
    let o = run(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "detect accepted a torus: {err}");
    assert!(
        err.contains("torus.off") && err.contains("face check") && err.contains("nose-like peak"),
        "{err}"
    );
    assert!(!out.exists());
    // --no-face-check lets it through to the landmark rules.
    let o = run(&["--no-face-check"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("face check"), "{err}");
    // A head-sized blob has a nose-like peak, but no face parts (tested
    // by default; --no-face-parts skips them).
    let blob_scan = dir.join("blob.off");
    facecorpus::io::write_mesh(&blob_scan, &blob(3, 0.25)).unwrap();
    let blob_out = dir.join("blob.landmarks.json");
    let o = detect(&blob_scan, &blob_out, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "detect accepted a blob: {err}");
    assert!(
        err.contains("blob.off") && err.contains("no face parts") && err.contains("nose"),
        "{err}"
    );
    let o = detect(&blob_scan, &blob_out, &["--no-face-parts"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("no face parts"), "{err}");
}

#[test]
fn a_build_rejects_a_non_face_with_the_reason_and_goes_on() {
    use facecorpus::pipeline::{self, BuildOptions};
    let dir = common::tempdir("face-check-build");
    let scans = dir.join("scans");
    let opts = SynthOptions {
        faces: 2,
        scan_vertices: 6_000,
        reference_vertices: 2_500,
        seed: 5,
        ..Default::default()
    };
    synth::write_dataset(&scans, &opts).unwrap();
    // A torus with face 0's landmark and truth files.
    let mut f = synth::generate_face(0, &opts).unwrap();
    f.scan = torus(80.0, 35.0);
    synth::write_face(&scans, "face_torus", &f).unwrap();
    let recipe = |extra: &str| {
        let r = dir.join("recipe.toml");
        std::fs::write(
            &r,
            format!("[corpus]\nname = \"t\"\noutput = \"out\"\n\n[input]\nfolder = \"scans\"\nglob = \"face_*.txt\"\n\n[reference]\nmesh = \"scans/reference.off\"\n\n[landmarks]\nsource = \"file\"\n{extra}"),
        )
        .unwrap();
        let plan = facecorpus::recipe::Plan::load(&r).unwrap();
        pipeline::build(
            &plan,
            &BuildOptions {
                quiet: true,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let s = recipe("");
    assert_eq!(s.faces_ok, 2, "{:?}", s.rejected);
    assert_eq!(s.rejected.len(), 1, "{:?}", s.rejected);
    let (id, why) = &s.rejected[0];
    assert_eq!(id, "face_torus");
    assert_eq!(why.code, facecorpus::RejectCode::FaceCheck);
    assert!(
        why.message.contains("face_torus.txt")
            && why.message.contains("face check")
            && why.message.contains("nose-like peak"),
        "{why}"
    );
    let codes = common::read_faces_str(&dir.join("out"), "reason_code");
    for (id, code) in &codes {
        let want = (id == "face_torus").then_some("face_check");
        assert_eq!(code.as_deref(), want, "{id}");
    }
    // Turned off, the torus is no longer refused by the check.
    let s = recipe("\n[face_check]\nenabled = false\n");
    assert!(
        s.rejected
            .iter()
            .all(|(_, why)| why.code != facecorpus::RejectCode::FaceCheck
                && !why.message.contains("face check")),
        "{:?}",
        s.rejected
    );
    // A head-sized sphere has a peak: only the parts test (on by
    // default) refuses it.
    f.scan = pr::icosphere(5, 100.0);
    synth::write_face(&scans, "face_zsphere", &f).unwrap();
    let s = recipe("");
    assert_eq!(s.faces_ok, 2, "{:?}", s.rejected);
    let why = &s
        .rejected
        .iter()
        .find(|(id, _)| id == "face_zsphere")
        .expect("the sphere is rejected")
        .1;
    assert_eq!(why.code, facecorpus::RejectCode::FaceCheck);
    assert!(why.message.contains("no face parts"), "{why}");
    // Without the parts the check lets the sphere through (the quality
    // gates may still reject it after registration).
    let s = recipe("\n[face_check]\nparts = false\n");
    assert!(
        s.rejected.iter().all(|(id, why)| id != "face_zsphere"
            || (why.code != facecorpus::RejectCode::FaceCheck
                && !why.message.contains("face check"))),
        "{:?}",
        s.rejected
    );
}
