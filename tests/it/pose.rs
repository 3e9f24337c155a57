//! The pose search (src/landmarks/pose/) on prepared scans: a face
//! turned by a known rotation is found turned by it, a face upside down
//! or on its side in its declared frame is a wrong frame, an upright face
//! is not. The ignored `measure_pose` prints the table of docs/pose.md
//! over every face the project has.

use crate::common;

use facecorpus::landmarks::pose::{
    self, compose, rotation, rotation_angle, transpose, Pose, PoseParams,
};
use facecorpus::mesh::{self, Mesh};
use facecorpus::synth::{self, sfm, SynthOptions};
use std::path::Path;
use std::time::Instant;

use crate::common::{demo_face, prepared_mesh as prepare};

/// `m` turned by `r` about its bounding-box centre.
fn turned(m: &Mesh, r: &[[f64; 3]; 3]) -> Mesh {
    let (lo, hi) = m.bounds().unwrap();
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let mut t = m.clone();
    for p in &mut t.positions {
        *p = pose::turn_about(r, c, *p);
    }
    t
}

/// The pose of `m` as the build estimates it.
fn estimate(m: &Mesh) -> Option<Pose> {
    let tips = pose::front_tips(m);
    let n = m.vertex_normals();
    pose::estimate(m, &n, &tips, PARAMS.max_deg)
}

const PARAMS: PoseParams = PoseParams {
    min_deg: 5.0,
    max_deg: 45.0,
    margin: 1.2,
};

#[test]
fn a_demo_face_turned_by_a_known_rotation_is_found_turned_by_it() {
    let m = prepare(demo_face(3));
    let upright = estimate(&m).unwrap();
    assert!(!upright.wrong_frame(&PARAMS), "{upright:?}");
    assert!(upright.angle_deg < 5.0, "{upright:?}");
    for (axis, deg) in [([1.0, 0.0, 0.0], 20.0), ([0.3, -0.5, 0.8], 18.0)] {
        let r = rotation(axis, deg);
        let p = estimate(&turned(&m, &r)).unwrap();
        // The turned face's pose is the rotation after the upright pose.
        let err = rotation_angle(&compose(p.rigid.0, transpose(compose(r, upright.rigid.0))));
        // The tuning set's 20-degree tilts: 2.8 degrees mean error (docs/pose.md).
        assert!(
            err < 5.0,
            "{deg} deg about {axis:?}: error {err:.2} deg, {p:?}"
        );
        assert!(!p.wrong_frame(&PARAMS));
        assert!(p.correction(&PARAMS).is_some());
    }
    for q in [90.0, 180.0, 270.0] {
        let p = estimate(&turned(&m, &rotation([0.0, 1.0, 0.0], q))).unwrap();
        assert!(p.wrong_frame(&PARAMS), "turned {q} deg: {p:?}");
    }
}

/// One face's line: the upright estimate, then each turn's verdict.
struct Row {
    upright_deg: f64,
    upright_rms: f64,
    upright_refused: bool,
    upright_share: f64,
    side_refused: usize,
    upside_down_refused: usize,
    /// Turns refused by the parts alone ([`Pose::parts_turned`]).
    by_parts: usize,
    tilt_err: Vec<f64>,
    ms: f64,
}

fn measure(name: &str, m: &Mesh, seed: u64) -> Row {
    let t = Instant::now();
    let up = estimate(m).unwrap();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let (mut side_refused, mut upside_down_refused, mut by_parts) = (0, 0, 0);
    for q in [90.0, 180.0, 270.0] {
        let p = estimate(&turned(m, &rotation([0.0, 1.0, 0.0], q)));
        if let Some(p) = &p {
            println!(
                "    TURN\t{name}\t{q}\t{:.0}\t{:.2}\t{:.2}\t{}",
                p.up_deg,
                p.declared_rms_mm.map_or(f64::NAN, |d| d / p.rms_mm),
                p.declared_regions.map_or(f64::NAN, |d| pose::weakest(&d)),
                p.parts_turned() as u8
            );
        }
        if p.as_ref().is_some_and(|p| p.wrong_frame(&PARAMS)) {
            // Refused by the parts alone: the fit's other rules let it pass.
            let parts_only = p.as_ref().is_some_and(|p| !p.turned_by_fit(&PARAMS));
            by_parts += parts_only as usize;
            if q == 180.0 {
                upside_down_refused += 1;
            } else {
                side_refused += 1;
            }
        } else {
            println!("    {name}: turned {q} accepted: {p:?}");
        }
    }
    // Two tilts of 20 degrees about random axes in the face's plane mix.
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut r = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % 20_001) as f64 / 10_000.0 - 1.0
    };
    let mut tilt_err = Vec::new();
    for _ in 0..2 {
        let axis = [r(), 0.5 * r(), r()];
        let rt = rotation(axis, 20.0);
        match estimate(&turned(m, &rt)) {
            Some(p) => tilt_err.push(rotation_angle(&compose(
                p.rigid.0,
                transpose(compose(rt, up.rigid.0)),
            ))),
            None => tilt_err.push(f64::NAN),
        }
    }
    println!(
        "  {name}: upright {:.1} deg (up {:.1}, rms {:.2} mm, share {:.2}, scale {:.2}, {ms:.0} ms), tilt errors {:?}",
        up.angle_deg,
        up.up_deg,
        up.rms_mm,
        up.share,
        up.rigid.2,
        tilt_err
            .iter()
            .map(|e| format!("{e:.1}"))
            .collect::<Vec<_>>()
    );
    Row {
        upright_deg: up.angle_deg,
        upright_rms: up.rms_mm,
        upright_refused: up.wrong_frame(&PARAMS),
        upright_share: up.share,
        side_refused,
        upside_down_refused,
        by_parts,
        tilt_err,
        ms,
    }
}

fn summary(set: &str, rows: &[Row]) {
    let max = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0, f64::max);
    let n = rows.len();
    let mut ms: Vec<f64> = rows.iter().map(|r| r.ms).collect();
    ms.sort_by(f64::total_cmp);
    let tilts: Vec<f64> = rows.iter().flat_map(|r| r.tilt_err.clone()).collect();
    let mean_tilt = tilts.iter().sum::<f64>() / tilts.len() as f64;
    println!(
        "| {set} | {n} | {:.1} | {:.2} | {:.2} | {} | {} of {} | {} of {} | {} | {mean_tilt:.1} / {:.1} | {:.0} |",
        max(&mut rows.iter().map(|r| r.upright_deg)),
        max(&mut rows.iter().map(|r| r.upright_rms)),
        rows.iter().map(|r| r.upright_share).fold(1.0, f64::min),
        rows.iter().filter(|r| r.upright_refused).count(),
        rows.iter().map(|r| r.side_refused).sum::<usize>(),
        2 * n,
        rows.iter().map(|r| r.upside_down_refused).sum::<usize>(),
        n,
        rows.iter().map(|r| r.by_parts).sum::<usize>(),
        max(&mut tilts.iter().copied()),
        ms[n / 2]
    );
}

#[test]
#[ignore]
fn measure_pose() {
    let n = |k: usize| {
        if std::env::var_os("FC_QUICK").is_some() {
            k.min(4)
        } else {
            k
        }
    };
    let mut table = Vec::new();
    let rows: Vec<Row> = (0..n(24))
        .map(|k| measure(&format!("demo {k}"), &prepare(demo_face(k)), k as u64))
        .collect();
    table.push(("synthetic, demo recipe (tuning set)", rows));
    // The face check's tuning faces, tuning the parts' verdict on the
    // frame (docs/pose.md).
    let rows: Vec<Row> = (1..=n(22))
        .map(|k| {
            let rel = format!("meshmonk/simulated/SIMPOP_{k:02}.obj");
            let m = prepare(common::real_in_canonical_frame(&rel));
            measure(&format!("SIMPOP {k}"), &m, 200 + k as u64)
        })
        .collect();
    table.push(("MeshMonk SIMPOP 1-22 (tuning set of the parts)", rows));
    // FC_TUNING: only the tuning sets (the others stay out of every choice).
    if std::env::var_os("FC_TUNING").is_some() {
        for (set, rows) in &table {
            summary(set, rows);
        }
        return;
    }
    let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let opts = sfm::SfmDatasetOptions {
        faces: 150,
        ..Default::default()
    };
    let rows: Vec<Row> = (0..n(30))
        .map(|k| {
            let m = prepare(sfm::dataset_face(&model, k, &opts).unwrap().scan);
            measure(&format!("Surrey {k}"), &m, 100 + k as u64)
        })
        .collect();
    table.push(("Surrey re-scans (first 30)", rows));
    let mut rows = vec![measure(
        "Template",
        &prepare(common::real_in_canonical_frame("meshmonk/Template.obj")),
        200,
    )];
    for k in (23..=45).take(n(23)) {
        let rel = format!("meshmonk/simulated/SIMPOP_{k:02}.obj");
        rows.push(measure(
            &format!("SIMPOP {k}"),
            &prepare(common::real_in_canonical_frame(&rel)),
            200 + k as u64,
        ));
    }
    table.push(("MeshMonk Template + SIMPOP 23-45", rows));
    let rows = vec![
        measure(
            "james",
            &prepare(common::real_in_canonical_frame("menpo3d/james.obj")),
            300,
        ),
        measure(
            "DemoFace_10K",
            &prepare(common::real_in_canonical_frame("meshmonk/DemoFace_10K.obj")),
            301,
        ),
    ];
    table.push(("real scans: james, DemoFace_10K", rows));
    println!("| set | faces | largest upright angle (deg) | largest upright rms (mm) | smallest upright share | upright refused | on its side refused | upside down refused | turns refused by the parts alone | 20 deg tilt error mean / max (deg) | median ms |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (set, rows) in &table {
        summary(set, rows);
    }
}

/// The expert rules' error (mean over the landmarks found, mm), the
/// count found, and whether the face was turned upright, on the scan `m`
/// turned by `r`, with the pose search and its correction on (from
/// `pose_on` degrees) or off.
fn rules_error(
    m: &Mesh,
    feats: &facecorpus::geometry::features::VertexFeatures,
    truth: &facecorpus::landmarks::Landmarks,
    r: &[[f64; 3]; 3],
    pose_on: Option<f64>,
) -> (f64, usize, bool) {
    use facecorpus::landmarks::expert::ExpertParams;
    let (lo, hi) = m.bounds().unwrap();
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let (tm, tf) = pose::turned(m, feats, r, c);
    let truth = truth.map(|p| pose::turn_about(r, c, p));
    let params = ExpertParams {
        pose: pose_on.is_some(),
        pose_correct: true,
        pose_min_deg: pose_on.unwrap_or(10.0),
        frame_check: false,
        ..Default::default()
    };
    let mm = facecorpus::geometry::normalise::unit_height_scale(&tm).unwrap();
    let d = facecorpus::landmarks::detect::detect_face(&tm, &tf, mm, &params, None, None).unwrap();
    let mut sum = 0.0;
    let mut n = 0;
    for (name, p) in &d.landmarks.0 {
        if let Some(t) = truth.get(*name) {
            sum += mesh::dist(*p, t);
            n += 1;
        }
    }
    (
        sum / n.max(1) as f64,
        n,
        d.pose.is_some_and(|p| p.corrected),
    )
}

#[test]
#[ignore]
fn measure_tilt() {
    let faces = std::env::var("FC_FACES").map_or(12, |v| v.parse().unwrap());
    let opts = SynthOptions {
        scan_vertices: 65_000,
        seed: 1,
        ..Default::default()
    };
    let tilts = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0];
    let mut off = vec![(0.0, 0usize); tilts.len()];
    let mut on = vec![(0.0, 0usize); tilts.len()];
    for k in 0..faces {
        let f = synth::generate_face(k, &opts).unwrap();
        let m = prepare(f.scan.clone());
        let feats =
            facecorpus::geometry::features::compute_features(&m, &Default::default()).unwrap();
        let mut s = (k as u64 + 7).wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut r = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 20_001) as f64 / 10_000.0 - 1.0
        };
        let axis = [r(), 0.5 * r(), r()];
        for (i, deg) in tilts.iter().enumerate() {
            let rt = rotation(axis, *deg);
            let a = rules_error(&m, &feats, &f.landmarks, &rt, None);
            let b = rules_error(&m, &feats, &f.landmarks, &rt, Some(0.0));
            println!(
                "demo {k} tilt {deg}: as declared {:.2} mm ({} found), turned upright {:.2} mm ({} found)",
                a.0, a.1, b.0, b.1
            );
            off[i].0 += a.0 / faces as f64;
            off[i].1 += a.1;
            on[i].0 += b.0 / faces as f64;
            on[i].1 += b.1;
        }
    }
    println!("| tilt (deg) | as declared: mean error (mm) | found | turned upright: mean error (mm) | found |");
    println!("|---:|---:|---:|---:|---:|");
    for (i, deg) in tilts.iter().enumerate() {
        println!(
            "| {deg} | {:.2} | {} | {:.2} | {} |",
            off[i].0, off[i].1, on[i].0, on[i].1
        );
    }
}

/// The expert rules (`recipes/sfm.toml`'s thresholds, no model) on the
/// stress benchmark's baseline and pose faces (held out: measured after
/// every choice was made on the demo faces), with the pose search off and
/// on: mean error per landmark found, and the count found.
#[test]
#[ignore]
fn measure_stress_pose() {
    use facecorpus::synth::stress::{self, StressOptions, Variation};
    let plan = facecorpus::recipe::Plan::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/sfm.toml"),
    )
    .unwrap();
    let opts = StressOptions {
        model: common::samples().join("sfm"),
        faces: 5,
        seed: 15,
        ..Default::default()
    };
    println!(
        "| variation | pose search | mean error (mm) | found | worst face mean (mm) | corrected |"
    );
    println!("|---|---|---:|---:|---:|---:|");
    for v in [
        Variation::Baseline,
        Variation::Pose,
        Variation::Pinhole,
        Variation::Expression,
    ] {
        let mut rows = [(0.0, 0usize, 0.0f64, 0usize); 2];
        for k in 0..opts.faces {
            let f = stress::stress_face(&opts, v, k).unwrap();
            let m = prepare(f.scan.clone());
            let feats =
                facecorpus::geometry::features::compute_features(&m, &Default::default()).unwrap();
            let mm = facecorpus::geometry::normalise::unit_height_scale(&m).unwrap();
            for (i, on) in [false, true].into_iter().enumerate() {
                let params = facecorpus::landmarks::expert::ExpertParams {
                    pose: on,
                    pose_correct: on,
                    ..plan.expert
                };
                let d =
                    facecorpus::landmarks::detect::detect_face(&m, &feats, mm, &params, None, None)
                        .unwrap();
                let (mut sum, mut n) = (0.0, 0);
                for (name, p) in &d.landmarks.0 {
                    if let Some(t) = f.landmarks.get(*name) {
                        sum += mesh::dist(*p, t);
                        n += 1;
                    }
                }
                let face_mean = sum / n.max(1) as f64;
                println!(
                    "  {} {k} pose {on}: {face_mean:.2} mm over {n}, pose {:?}",
                    v.as_str(),
                    d.pose.as_ref().map(|p| (p.angle_deg.round(), p.corrected))
                );
                rows[i].0 += sum;
                rows[i].1 += n;
                rows[i].2 = rows[i].2.max(face_mean);
                rows[i].3 += d.pose.as_ref().is_some_and(|p| p.corrected) as usize;
            }
        }
        for (i, on) in ["off", "on"].iter().enumerate() {
            println!(
                "| {} | {on} | {:.2} | {} | {:.2} | {} |",
                v.as_str(),
                rows[i].0 / rows[i].1.max(1) as f64,
                rows[i].1,
                rows[i].2,
                rows[i].3
            );
        }
    }
}

#[test]
fn a_tilted_demo_face_is_landmarked_like_an_upright_one_when_turned_upright() {
    // Tuning set: 12 demo faces tilted by 20 degrees, the rules' mean
    // error 18.0 mm as declared and 6.6 mm turned upright (6.4 mm upright;
    // docs/pose.md).
    let opts = SynthOptions {
        scan_vertices: 65_000,
        seed: 1,
        ..Default::default()
    };
    let f = synth::generate_face(5, &opts).unwrap();
    let m = prepare(f.scan.clone());
    let feats = facecorpus::geometry::features::compute_features(&m, &Default::default()).unwrap();
    let none = rotation([1.0, 0.0, 0.0], 0.0);
    let upright = rules_error(&m, &feats, &f.landmarks, &none, None);
    let r = rotation([0.8, 0.2, 0.5], 20.0);
    let declared = rules_error(&m, &feats, &f.landmarks, &r, None);
    let corrected = rules_error(&m, &feats, &f.landmarks, &r, Some(5.0));
    assert!(corrected.2, "the 20-degree tilt was not corrected");
    assert!(
        corrected.0 < declared.0 && corrected.0 < upright.0 + 1.0,
        "upright {upright:?}, tilted as declared {declared:?}, turned upright {corrected:?}"
    );
}

#[test]
fn real_scans_on_their_side_are_refused_and_upright_are_not() {
    // Held out (measured after the choices): james and DemoFace_10K
    // upright are not refused, and on their side (90 and 270 degrees about
    // the front axis) are.
    for rel in ["menpo3d/james.obj", "meshmonk/DemoFace_10K.obj"] {
        let m = prepare(common::real_in_canonical_frame(rel));
        let p = estimate(&m).unwrap();
        assert!(!p.wrong_frame(&PARAMS), "{rel} upright: {p:?}");
        for q in [90.0, 270.0] {
            let p = estimate(&turned(&m, &rotation([0.0, 1.0, 0.0], q))).unwrap();
            assert!(p.wrong_frame(&PARAMS), "{rel} turned {q}: {p:?}");
            assert!(p.up_deg > 60.0, "{rel} turned {q}: {p:?}");
        }
    }
}

#[test]
fn detect_refuses_a_real_scan_on_its_side_with_the_pose_reason() {
    // james is stored +y up; declared +x up it lies on its side.
    let samples = common::samples();
    let d = common::tempdir("pose-detect");
    let out = d.join("james.landmarks.json");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(["detect", "--up", "+x", "--front", "+z", "--out"])
        .arg(&out)
        .arg(samples.join("menpo3d/james.obj"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("the face's up points along"), "{err}");
    assert!(!out.exists());
    // Declared as stored, it is landmarked.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .args(["detect", "--up", "+y", "--front", "+z", "--out"])
        .arg(&out)
        .arg(samples.join("menpo3d/james.obj"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists());
}

/// The mean of rotations `rs`: the rotation nearest their sum (chordal
/// mean, by SVD).
fn mean_rotation(rs: &[[[f64; 3]; 3]]) -> [[f64; 3]; 3] {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for r in rs {
        m += nalgebra::Matrix3::from_fn(|i, j| r[i][j]);
    }
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = nalgebra::Matrix3::<f64>::identity();
    d[(2, 2)] = (u * vt).determinant().signum();
    let q = u * d * vt;
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| q[(i, j)]))
}

/// The expert rules' error (mean over the landmarks with truth, mm) on
/// `m` (features `feats`) turned by `tilt`: as declared (`None`), or
/// turned so that its estimated pose becomes `target` before the rules run
/// (`Some(target)`: the identity is the average face's upright), the
/// landmarks turned back. The rules' pose search is off in both.
fn rules_error_towards(
    m: &Mesh,
    feats: &facecorpus::geometry::features::VertexFeatures,
    truth: &facecorpus::landmarks::Landmarks,
    tilt: &[[f64; 3]; 3],
    target: Option<&[[f64; 3]; 3]>,
    expert: &facecorpus::landmarks::expert::ExpertParams,
) -> f64 {
    let (lo, hi) = m.bounds().unwrap();
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let (tm, tf) = pose::turned(m, feats, tilt, c);
    let truth = truth.map(|p| pose::turn_about(tilt, c, p));
    let params = facecorpus::landmarks::expert::ExpertParams {
        pose: false,
        pose_correct: false,
        frame_check: false,
        ..*expert
    };
    let (run_m, run_f, back) = match target {
        None => (tm, tf, None),
        Some(t) => {
            let p = estimate(&tm).unwrap();
            let turn = compose(*t, transpose(p.rigid.0));
            let (lo, hi) = tm.bounds().unwrap();
            let c2 = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
            let (um, uf) = pose::turned(&tm, &tf, &turn, c2);
            (um, uf, Some((transpose(turn), c2)))
        }
    };
    let mm = facecorpus::geometry::normalise::unit_height_scale(&run_m).unwrap();
    let d = facecorpus::landmarks::detect::detect_face(&run_m, &run_f, mm, &params, None, None)
        .unwrap();
    let (mut sum, mut n) = (0.0, 0);
    for (name, p) in &d.landmarks.0 {
        let p = back.map_or(*p, |(r, c)| pose::turn_about(&r, c, *p));
        if let Some(t) = truth.get(*name) {
            sum += mesh::dist(p, t);
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

/// Tuning only (recipes/sfm.toml's train split; no test face, no stress
/// face): does turning a tilted face to the *training faces'* mean pose,
/// instead of the average face's upright, keep what the correction gains
/// without its cost on faces upright in their own convention (docs/pose.md,
/// "Why the correction is off by default")? The mean pose is taken over
/// 20 train faces, the rules (sfm.toml's thresholds, no model) run on 20
/// others, upright and tilted by 20 degrees about two random axes each.
#[test]
#[ignore]
fn measure_correction_towards_the_training_pose() {
    use facecorpus::recipe::Plan;
    let plan = Plan::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/sfm.toml")).unwrap();
    let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let train: Vec<usize> = (0..plan.sfm.faces)
        .filter(|k| {
            facecorpus::pipeline::split_of(
                &format!("sfm_{k:03}"),
                plan.split.seed,
                plan.split.test_fraction,
            ) == "train"
        })
        .collect();
    let face = |k: usize| sfm::dataset_face(&model, k, &plan.sfm).unwrap();
    let poses: Vec<[[f64; 3]; 3]> = train[..20]
        .iter()
        .map(|&k| estimate(&prepare(face(k).scan)).unwrap().rigid.0)
        .collect();
    let mean = mean_rotation(&poses);
    let spread: Vec<f64> = poses
        .iter()
        .map(|r| rotation_angle(&compose(*r, transpose(mean))))
        .collect();
    println!(
        "training mean pose: {:.1} deg from the average face's upright; the 20 faces {:.1} to {:.1} deg from it",
        rotation_angle(&mean),
        spread.iter().copied().fold(f64::INFINITY, f64::min),
        spread.iter().copied().fold(0.0, f64::max)
    );
    let upright = rotation([1.0, 0.0, 0.0], 0.0);
    let mut sums = [[0.0; 3]; 2];
    let mut n = [0usize; 2];
    for (i, &k) in train[20..40].iter().enumerate() {
        let f = face(k);
        let m = prepare(f.scan.clone());
        let feats =
            facecorpus::geometry::features::compute_features(&m, &Default::default()).unwrap();
        let mut s = (k as u64 + 11).wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut r = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 20_001) as f64 / 10_000.0 - 1.0
        };
        let tilts = [
            upright,
            rotation([r(), r(), r()], 20.0),
            rotation([r(), r(), r()], 20.0),
        ];
        for (t, tilt) in tilts.iter().enumerate() {
            let row = usize::from(t > 0);
            let e = [
                rules_error_towards(&m, &feats, &f.landmarks, tilt, None, &plan.expert),
                rules_error_towards(&m, &feats, &f.landmarks, tilt, Some(&upright), &plan.expert),
                rules_error_towards(&m, &feats, &f.landmarks, tilt, Some(&mean), &plan.expert),
            ];
            println!("  train face {i} (sfm_{k:03}) tilt {t}: {e:.2?}");
            for (j, x) in e.iter().enumerate() {
                sums[row][j] += x;
            }
            n[row] += 1;
        }
    }
    println!("| faces | as declared (mm) | turned to the average face's upright | turned to the training faces' mean pose |");
    println!("|---|---:|---:|---:|");
    for (row, name) in ["20 upright", "20 x 2 tilted 20 deg"].iter().enumerate() {
        let m = |j: usize| sums[row][j] / n[row] as f64;
        println!("| {name} | {:.2} | {:.2} | {:.2} |", m(0), m(1), m(2));
    }
}
