//! Spike removal (thesis 5.2.1), both rules: spikes injected into smooth
//! surfaces with known shape, the eye spikes of a synthetic scan whose
//! true surface is known, and tuning scans (synthetic and Surrey faces of
//! a seed no data set uses, with spikes of this file's own making) that
//! measure the build's order and rule against the thesis's
//! (docs/spikes.md).

use facecorpus::geometry::normals::NormalWeighting;
use facecorpus::geometry::primitives;
use facecorpus::geometry::spikes::{despike, DespikeParams, DespikeStop, SpikeRule};
use facecorpus::geometry::topology::EdgeTopology;
use facecorpus::mesh::Mesh;
use facecorpus::synth::{self, face, SynthOptions};

/// Twelve vertices spread over an 81 × 81 grid, pushed toward the viewer
/// (+y) by 3 to 8 mm, as the eye spikes of a laser scan.
fn inject(clean: &Mesh) -> (Mesh, Vec<usize>) {
    let mut m = clean.clone();
    let at: Vec<usize> = (0..12)
        .map(|i| {
            let (ix, iz) = (8 + (i * 37) % 65, 8 + (i * 53) % 65);
            iz * 81 + ix
        })
        .collect();
    for (k, &v) in at.iter().enumerate() {
        m.positions[v][1] += 3.0 + (k % 6) as f64;
    }
    (m, at)
}

/// Rings from the nearest of `src`.
fn rings_from(m: &Mesh, src: &[usize]) -> Vec<usize> {
    let topo = EdgeTopology::new(m.n_vertices(), &m.triangles);
    let (off, ring) = topo.vertex_rings(false);
    let mut d = vec![usize::MAX; m.n_vertices()];
    let mut queue: std::collections::VecDeque<usize> = src.iter().copied().collect();
    for &v in src {
        d[v] = 0;
    }
    while let Some(v) = queue.pop_front() {
        for &u in &ring[off[v] as usize..off[v + 1] as usize] {
            if d[u as usize] == usize::MAX {
                d[u as usize] = d[v] + 1;
                queue.push_back(u as usize);
            }
        }
    }
    d
}

/// x and z never change; the report's counts match the positions.
fn check_report(before: &Mesh, after: &Mesh, r: &facecorpus::geometry::spikes::DespikeReport) {
    let mut moved = 0;
    let mut worst: f64 = 0.0;
    for (p, q) in before.positions.iter().zip(&after.positions) {
        assert_eq!((p[0], p[2]), (q[0], q[2]), "only the front axis moves");
        if p[1] != q[1] {
            moved += 1;
            worst = worst.max((p[1] - q[1]).abs());
        }
    }
    assert_eq!(r.moved_vertices, moved);
    assert!((r.max_displacement - worst).abs() < 1e-12);
    assert!(r.rounds.len() <= 5);
}

fn with_rule(rule: SpikeRule) -> DespikeParams {
    DespikeParams {
        rule,
        ..DespikeParams::default()
    }
}

/// Both rules put every spike of a tilted plane back onto it exactly (the
/// median of a planar ring is the centre's height) and move nothing else.
#[test]
fn spikes_on_a_plane_facing_the_viewer_are_removed_and_nothing_else_moves() {
    let clean = primitives::height_field(81, 81, 40.0, |x, z| 0.2 * x - 0.1 * z + 3.0);
    let (spiky, at) = inject(&clean);
    for rule in [SpikeRule::Local, SpikeRule::Curvature] {
        let mut m = spiky.clone();
        let r = despike(&mut m, &with_rule(rule));
        check_report(&spiky, &m, &r);
        for v in 0..m.n_vertices() {
            if at.contains(&v) {
                let dev = (m.positions[v][1] - clean.positions[v][1]).abs();
                assert!(
                    dev < 1e-9,
                    "{rule:?}: spike {v} left {dev} mm off the plane"
                );
            } else {
                assert_eq!(
                    m.positions[v], spiky.positions[v],
                    "{rule:?}: vertex {v} moved"
                );
            }
        }
        assert_eq!(r.moved_vertices, 12, "{rule:?}");
        assert_eq!(r.stop, DespikeStop::FewCandidates, "{rule:?}");
    }
}

/// The local rule on clean surfaces that curve and slope more than a face
/// does, at a face scan's spacing: a sphere of radius 10 mm (a nose tip is
/// flatter), a plane tilted 70 degrees from the viewer (a cheek's side
/// seen by a frontal scanner), and its boundary: nothing moves.
#[test]
fn the_local_rule_leaves_clean_curved_steep_surfaces_and_their_borders_alone() {
    let cases = [
        (
            "cap of a 10 mm sphere",
            primitives::height_field(41, 41, 7.0, |x, z| (100.0 - x * x - z * z).max(0.0).sqrt()),
        ),
        (
            "plane tilted 70 degrees",
            primitives::height_field(81, 81, 40.0, |x, _| x * 70f64.to_radians().tan()),
        ),
    ];
    for (name, clean) in cases {
        let mut m = clean.clone();
        let r = despike(&mut m, &DespikeParams::default());
        assert_eq!(r.moved_vertices, 0, "{name}: {r:?}");
        assert_eq!(m, clean, "{name}");
    }
}

/// A spike on the border of a scan (an eye's rim, say) has a one-sided
/// ring: the local rule measures it against the plane of its neighbours
/// and puts it back onto that plane (exactly, on a tilted plane); the clean
/// border around it stays.
#[test]
fn the_local_rule_removes_a_spike_on_the_border() {
    let clean = primitives::height_field(41, 41, 20.0, |x, z| 0.1 * x + 0.05 * z);
    let mut spiky = clean.clone();
    // Vertex (20, 0) of the grid: the middle of the first row, a border.
    let v = 20;
    spiky.positions[v][1] += 5.0;
    let mut m = spiky.clone();
    let r = despike(&mut m, &DespikeParams::default());
    check_report(&spiky, &m, &r);
    assert_eq!(r.moved_vertices, 1, "{r:?}");
    let dev = (m.positions[v][1] - clean.positions[v][1]).abs();
    assert!(dev < 1e-9, "the border spike is left {dev} mm off");
    // A least height above the spike's leaves it.
    let mut m = spiky.clone();
    let r = despike(
        &mut m,
        &DespikeParams {
            min_height_mm: 10.0,
            ..DespikeParams::default()
        },
    );
    assert_eq!(
        r.moved_vertices, 0,
        "a 5 mm spike under a 10 mm floor: {r:?}"
    );
}

/// A smooth bump 10 mm high (Gaussian profile, σ 15 mm) on a 1 mm grid.
///
/// Bounds: every spike ends within 0.25 mm of the clean surface (measured
/// 0.14 mm), and so do its neighbours. Vertices three rings or more from
/// any spike are not spikes, but the thesis's band `mean ± 2 std` always
/// holds the tails of the clean surface's curvature, so the most curved of
/// them are median-filtered too: they move by less than 0.2 mm (measured
/// 0.14 mm), fewer than 10 % of them; on a flat patch (previous test)
/// nothing moves.
#[test]
fn spikes_on_a_smooth_bump_are_removed_and_far_vertices_barely_move() {
    let bump = |x: f64, z: f64| 10.0 * (-(x * x + z * z) / (2.0 * 15.0 * 15.0)).exp();
    let clean = primitives::height_field(81, 81, 40.0, bump);
    let (spiky, at) = inject(&clean);
    for rule in [SpikeRule::Local, SpikeRule::Curvature] {
        let mut m = spiky.clone();
        let r = despike(&mut m, &with_rule(rule));
        check_report(&spiky, &m, &r);
        let rings = rings_from(&m, &at);
        let (mut near_dev, mut far_move, mut far_moved, mut far) = (0.0f64, 0.0f64, 0, 0);
        for (v, &ring) in rings.iter().enumerate() {
            if ring <= 2 {
                near_dev = near_dev.max((m.positions[v][1] - clean.positions[v][1]).abs());
            } else {
                far += 1;
                let d = (m.positions[v][1] - spiky.positions[v][1]).abs();
                if d > 0.0 {
                    far_moved += 1;
                }
                far_move = far_move.max(d);
            }
        }
        println!(
            "bump, {rule:?}: {r:?}\nnear deviation {near_dev:.3} mm, far: {far_moved} of {far} moved, at most {far_move:.3} mm"
        );
        assert!(
            near_dev < 0.25,
            "{rule:?}: spikes left {near_dev} mm off the surface"
        );
        assert!(far_move < 0.2, "{rule:?}: far vertices moved {far_move} mm");
        assert!(
            far_moved * 10 < far,
            "{rule:?}: {far_moved} of {far} far vertices moved"
        );
        // The local rule touches nothing but the spikes.
        if rule == SpikeRule::Local {
            assert_eq!(r.moved_vertices, at.len(), "{r:?}");
        }
    }
}

/// The synthetic scanner throws 6 spikes of 3 to 8 mm toward the viewer
/// into each eye; the true surface point of every scan vertex is known.
///
/// Bounds: every spike ends within 1 mm of the true surface (measured
/// 0.53 mm; the eye is the most curved part of the face, and the median of
/// the neighbours carries their 0.1 mm noise and the local slope), and the
/// scan's RMS deviation from the truth along the front axis falls (0.131
/// to 0.091 mm measured), with either rule. With Max-weighted normals the
/// curvature estimator hardly sees the spikes and the largest survives,
/// which is why the curvature rule's default is area weighting.
#[test]
fn eye_spikes_of_a_synthetic_scan_are_removed() {
    let opts = SynthOptions {
        faces: 1,
        scan_vertices: 30_000,
        ..SynthOptions::default()
    };
    let f = synth::generate_face(0, &opts).unwrap();
    let truth: Vec<f64> = f
        .scan_st
        .iter()
        .map(|&(s, t)| face::position(&f.identity, s, t)[1])
        .collect();
    let dev = |m: &Mesh| -> Vec<f64> {
        m.positions
            .iter()
            .zip(&truth)
            .map(|(p, y)| p[1] - y)
            .collect()
    };
    let rms = |d: &[f64]| (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    let d0 = dev(&f.scan);
    let spikes: Vec<usize> = (0..d0.len()).filter(|&v| d0[v] > 2.0).collect();
    assert!(spikes.len() >= 10, "{} spikes", spikes.len());
    let mut m = f.scan.clone();
    let r = despike(&mut m, &with_rule(SpikeRule::Curvature));
    check_report(&f.scan, &m, &r);
    let d1 = dev(&m);
    let worst = spikes.iter().map(|&v| d1[v].abs()).fold(0.0, f64::max);
    println!(
        "synthetic scan: {} spikes up to {:.2} mm -> {worst:.3} mm; RMS {:.4} -> {:.4} mm; \
         {} vertices moved (mean {:.3}, max {:.3} mm); rounds {:?}",
        spikes.len(),
        spikes.iter().map(|&v| d0[v]).fold(0.0, f64::max),
        rms(&d0),
        rms(&d1),
        r.moved_vertices,
        r.mean_displacement,
        r.max_displacement,
        r.rounds
            .iter()
            .map(|x| (x.candidates, x.moved))
            .collect::<Vec<_>>()
    );
    assert!(worst < 1.0, "a spike is left {worst} mm off the surface");
    assert!(rms(&d1) < rms(&d0));
    let mut m = f.scan.clone();
    let r = despike(&mut m, &DespikeParams::default());
    check_report(&f.scan, &m, &r);
    let d1 = dev(&m);
    let worst = spikes.iter().map(|&v| d1[v].abs()).fold(0.0, f64::max);
    println!(
        "local rule: spikes -> {worst:.3} mm; RMS {:.4} mm; {} vertices moved",
        rms(&d1),
        r.moved_vertices
    );
    assert!(
        worst < 1.0,
        "local rule: a spike is left {worst} mm off the surface"
    );
    assert!(rms(&d1) < rms(&d0));
    // Max's normal weights hide the spikes from the curvature.
    let mut max_params = with_rule(SpikeRule::Curvature);
    max_params.normals.weighting = NormalWeighting::Max;
    let mut m2 = f.scan.clone();
    despike(&mut m2, &max_params);
    let d2 = dev(&m2);
    let worst_max = spikes.iter().map(|&v| d2[v].abs()).fold(0.0, f64::max);
    assert!(worst_max > 3.0, "{worst_max}");
}

#[test]
fn bad_parameters_name_their_key() {
    for (p, key) in [
        (
            DespikeParams {
                sigmas: 0.0,
                ..DespikeParams::default()
            },
            "despike.sigmas",
        ),
        (
            DespikeParams {
                iterations: 5000,
                ..DespikeParams::default()
            },
            "despike.iterations",
        ),
        (
            DespikeParams {
                min_height_mm: 0.0,
                ..DespikeParams::default()
            },
            "despike.min_height_mm",
        ),
        (
            DespikeParams {
                edge_factor: f64::NAN,
                ..DespikeParams::default()
            },
            "despike.edge_factor",
        ),
    ] {
        assert!(p.validate().unwrap_err().to_string().contains(key));
    }
    let toml = "rule = \"curvature\"\ncurvature = \"mean\"\nsigmas = 2.5\n";
    let p: DespikeParams = toml::from_str(toml).unwrap();
    assert_eq!(p.rule, SpikeRule::Curvature);
    assert_eq!(p.sigmas, 2.5);
    assert_eq!(DespikeParams::default().rule, SpikeRule::Local);
    assert!(toml::from_str::<DespikeParams>("rule = \"median\"").is_err());
    assert_eq!(p.iterations, 5);
    assert!(toml::from_str::<DespikeParams>("sigma = 2").is_err());
}

// ---------------------------------------------------------------------
// Spikes as the build meets them: the order of smoothing and spike
// removal, and the two candidate rules, on tuning faces (seeds no data
// set of the project uses, and spikes of this file's own making).
// ---------------------------------------------------------------------

use crate::common;

use facecorpus::geometry::smooth::{taubin, TaubinParams};
use facecorpus::geometry::spatial::SurfaceIndex;
use facecorpus::landmarks::LandmarkName;
use facecorpus::synth::sfm::{self, SfmDatasetOptions, SurreyModel};
use rand::{Rng, SeedableRng};

/// The seed of the tuning faces here (the demo uses 1, synth150 2018, the
/// Surrey recipe 1, the stress benchmark its own identity stream).
const TUNING_SEED: u64 = 77;

/// Throws `count` spikes toward the viewer (+y) at interior vertices
/// within 70 mm of `centre`, 2 to 15 mm tall; a third of them lift one
/// ring neighbour too, so some spikes are two vertices wide.
fn scatter_spikes(m: &mut Mesh, centre: [f64; 3], count: usize, seed: u64) -> usize {
    let topo = EdgeTopology::new(m.n_vertices(), &m.triangles);
    let boundary = topo.boundary_vertices();
    let (off, ring) = topo.vertex_rings(false);
    let near: Vec<usize> = (0..m.n_vertices())
        .filter(|&v| !boundary[v] && facecorpus::mesh::dist(m.positions[v], centre) < 70.0)
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut lifted = 0;
    for _ in 0..count {
        let v = near[rng.random_range(0..near.len())];
        m.positions[v][1] += rng.random_range(2.0..15.0);
        lifted += 1;
        if rng.random::<f64>() < 1.0 / 3.0 {
            let nb = &ring[off[v] as usize..off[v + 1] as usize];
            let u = nb[rng.random_range(0..nb.len())] as usize;
            m.positions[u][1] += rng.random_range(2.0..15.0);
            lifted += 1;
        }
    }
    lifted
}

/// Each vertex's distance (mm) to the true surface of a scan.
type TruthDistance = Box<dyn Fn(&Mesh) -> Vec<f64>>;

/// One tuning scan: the raw mesh and each vertex's distance to the true
/// surface.
struct TuningScan {
    name: String,
    scan: Mesh,
    truth: TruthDistance,
}

fn tuning_scans(spiky: bool) -> Vec<TuningScan> {
    let mut out = Vec::new();
    for (n, k) in [(65_000usize, 0usize), (65_000, 1), (30_000, 2), (8_000, 3)] {
        let opts = SynthOptions {
            faces: 4,
            scan_vertices: n,
            seed: TUNING_SEED,
            spikes_per_eye: if spiky { 6 } else { 0 },
            ..SynthOptions::default()
        };
        let f = synth::generate_face(k, &opts).unwrap();
        let mut scan = f.scan.clone();
        if spiky {
            let tip = f.landmarks.get(LandmarkName::Pronasal).unwrap();
            scatter_spikes(&mut scan, tip, 30, 1000 + k as u64);
        }
        let truth: Vec<[f64; 3]> = f
            .scan_st
            .iter()
            .map(|&(s, t)| face::position(&f.identity, s, t))
            .collect();
        out.push(TuningScan {
            name: format!("synthetic {k} ({n})"),
            scan,
            truth: Box::new(move |m: &Mesh| {
                m.positions
                    .iter()
                    .zip(&truth)
                    .map(|(p, q)| facecorpus::mesh::dist(*p, *q))
                    .collect()
            }),
        });
    }
    let model = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    for k in 0..4 {
        let opts = SfmDatasetOptions {
            seed: TUNING_SEED,
            spikes_per_eye: if spiky { 6 } else { 0 },
            scan_vertices: if k == 3 { 8_000 } else { 30_000 },
            ..SfmDatasetOptions::default()
        };
        let f = sfm::dataset_face(&model, k, &opts).unwrap();
        let mut scan = f.scan.clone();
        if spiky {
            let tip = f.landmarks.get(LandmarkName::Pronasal).unwrap();
            scatter_spikes(&mut scan, tip, 30, 2000 + k as u64);
        }
        let index = SurfaceIndex::new(&f.truth).unwrap();
        out.push(TuningScan {
            name: format!("Surrey {k} ({})", opts.scan_vertices),
            scan,
            truth: Box::new(move |m: &Mesh| {
                m.positions
                    .iter()
                    .map(|&p| index.closest(p).t.abs())
                    .collect()
            }),
        });
    }
    out
}

/// Smoothing and spike removal in one of the orders.
fn prepare(scan: &Mesh, rule: Option<SpikeRule>, despike_first: bool) -> Mesh {
    let mut m = scan.clone();
    let params = rule.map(with_rule);
    if despike_first {
        if let Some(p) = &params {
            despike(&mut m, p);
        }
    }
    taubin(&mut m, &TaubinParams::default());
    if !despike_first {
        if let Some(p) = &params {
            despike(&mut m, p);
        }
    }
    m
}

/// Prints, per scan and order, how many vertices lie more than 1 and
/// 2 mm off the true surface and the largest distance, for the spiky
/// tuning scans and the same scans without spikes.
#[test]
#[ignore = "a measurement: cargo test --release --test geometry_spikes -- --ignored measure --nocapture"]
fn measure_spike_removal_on_tuning_scans() {
    let configs: [(&str, Option<SpikeRule>, bool); 5] = [
        ("smooth only", None, false),
        ("smooth, curvature", Some(SpikeRule::Curvature), false),
        ("curvature, smooth", Some(SpikeRule::Curvature), true),
        ("smooth, local", Some(SpikeRule::Local), false),
        ("local, smooth", Some(SpikeRule::Local), true),
    ];
    for spiky in [true, false] {
        println!("\n{} scans", if spiky { "spiky" } else { "clean" });
        println!("| scan | {} |", configs.map(|c| c.0).join(" | "));
        let mut totals = vec![(0usize, 0usize, 0.0f64, 0.0f64, 0usize); configs.len()];
        for s in tuning_scans(spiky) {
            let mut row = format!("| {} |", s.name);
            for (i, (_, rule, first)) in configs.iter().enumerate() {
                let d = (s.truth)(&prepare(&s.scan, *rule, *first));
                let over1 = d.iter().filter(|&&x| x > 1.0).count();
                let over2 = d.iter().filter(|&&x| x > 2.0).count();
                let max = d.iter().copied().fold(0.0, f64::max);
                let mean = d.iter().sum::<f64>() / d.len() as f64;
                row += &format!(" {over1} / {over2} / {max:.2} / {mean:.3} |");
                let t = &mut totals[i];
                *t = (t.0 + over1, t.1 + over2, t.2.max(max), t.3 + mean, t.4 + 1);
            }
            println!("{row}");
        }
        let mut row = "| all |".to_string();
        for t in &totals {
            row += &format!(
                " {} / {} / {:.2} / {:.3} |",
                t.0,
                t.1,
                t.2,
                t.3 / t.4 as f64
            );
        }
        println!("{row}");
    }
}

/// Vertices more than 1 and 2 mm off the true surface, summed over the
/// tuning scans, after `prepare` in one order.
fn off_surface(spiky: bool, rule: Option<SpikeRule>, despike_first: bool) -> (usize, usize) {
    tuning_scans(spiky).iter().fold((0, 0), |(a, b), s| {
        let d = (s.truth)(&prepare(&s.scan, rule, despike_first));
        (
            a + d.iter().filter(|&&x| x > 1.0).count(),
            b + d.iter().filter(|&&x| x > 2.0).count(),
        )
    })
}

/// The build's order and rule (spike removal by the local rule, then
/// smoothing) on the tuning scans (8 faces, eye spikes and 30 spikes of 2
/// to 15 mm scattered over each face): the spikes leave few vertices off
/// the surface beyond what the clean scans have, and far fewer than the
/// thesis's order and rule (smoothing, then the curvature band); and on
/// the clean scans spike removal puts no vertex further off.
///
/// Measured: vertices more than 2 mm off, spiky 69 (thesis's order 166),
/// clean 40 (smoothing alone 40); more than 1 mm, clean 690 (690).
#[test]
fn the_build_order_removes_the_spikes_smoothing_would_spread() {
    let (clean1, clean2) = off_surface(false, None, false);
    let (ours_clean1, ours_clean2) = off_surface(false, Some(SpikeRule::Local), true);
    let (_, ours2) = off_surface(true, Some(SpikeRule::Local), true);
    let (_, thesis2) = off_surface(true, Some(SpikeRule::Curvature), false);
    println!(
        "> 2 mm: clean {clean2} (despiked {ours_clean2}), spiky {ours2}, thesis order {thesis2}; \
         > 1 mm clean {clean1} (despiked {ours_clean1})"
    );
    assert!(
        ours_clean1 <= clean1 + 5 && ours_clean2 <= clean2 + 2,
        "clean surface damaged"
    );
    assert!(
        ours2 <= clean2 + 35,
        "{ours2} vertices off by 2 mm (clean {clean2})"
    );
    assert!(
        thesis2.saturating_sub(clean2) > 3 * ours2.saturating_sub(clean2),
        "the thesis's order: {thesis2}, ours {ours2}, clean {clean2}"
    );
}

/// Clean sparse faces (16 Surrey faces, half of them with a strong
/// expression, so open mouths and steep sides at a wide spacing, and 8
/// synthetic ones), at 8,000, 4,000 and 2,500 vertices, each despiked by
/// the local rule with `edge_factor` 1, 1.5 (the default) and 2: how many
/// vertices move, and how far the moved ones end from the true surface.
#[test]
#[ignore = "a measurement: cargo test --release --test geometry_spikes -- --ignored measure --nocapture"]
fn measure_moves_on_clean_sparse_faces() {
    let model = SurreyModel::load(&common::samples().join("sfm")).unwrap();
    println!("| vertices | edge_factor | Surrey: moved, farthest (mm) | synthetic: moved, farthest (mm) |");
    println!("|---:|---:|---|---|");
    for n in [8_000usize, 4_000, 2_500] {
        for edge_factor in [1.0, 1.5, 2.0] {
            let params = DespikeParams {
                edge_factor,
                ..DespikeParams::default()
            };
            let (mut moved, mut worst) = (0usize, 0.0f64);
            for k in 0..16 {
                let opts = SfmDatasetOptions {
                    seed: TUNING_SEED,
                    spikes_per_eye: 0,
                    scan_vertices: n,
                    expression_fraction: 0.5,
                    expression_weight: (0.7, 1.0),
                    ..SfmDatasetOptions::default()
                };
                let f = sfm::dataset_face(&model, k, &opts).unwrap();
                let index = SurfaceIndex::new(&f.truth).unwrap();
                let mut m = f.scan.clone();
                despike(&mut m, &params);
                for (p, q) in m.positions.iter().zip(&f.scan.positions) {
                    if p != q {
                        moved += 1;
                        worst = worst.max(index.closest(*p).t);
                    }
                }
            }
            let (mut s_moved, mut s_worst) = (0usize, 0.0f64);
            for k in 0..8 {
                let opts = SynthOptions {
                    faces: 8,
                    scan_vertices: n,
                    seed: TUNING_SEED,
                    spikes_per_eye: 0,
                    ..SynthOptions::default()
                };
                let f = synth::generate_face(k, &opts).unwrap();
                let mut m = f.scan.clone();
                despike(&mut m, &params);
                for (v, (p, q)) in m.positions.iter().zip(&f.scan.positions).enumerate() {
                    if p != q {
                        s_moved += 1;
                        let (s, t) = f.scan_st[v];
                        let truth = face::position(&f.identity, s, t);
                        s_worst = s_worst.max(facecorpus::mesh::dist(*p, truth));
                    }
                }
            }
            println!("| {n} | {edge_factor} | {moved}, {worst:.2} | {s_moved}, {s_worst:.2} |");
        }
    }
}
