//! The frame check (src/landmarks/frame_check.rs): a face upside down or
//! on its side in its declared frame is refused after the expert rules;
//! the same face upright is not. The ignored `measure_turns` prints, for
//! every face the project has, how many expert landmarks the rules find
//! on it turned by 0, 90, 180 and 270 degrees about the front axis (the
//! table of docs/face-check.md).

use crate::common;

use facecorpus::geometry::features::{compute_features, VertexFeatures};
use facecorpus::landmarks::expert::{expert_landmarks, ExpertParams};
use facecorpus::landmarks::frame_check;
use facecorpus::mesh::Mesh;
use facecorpus::synth::{self, sfm, SynthOptions};

/// A face prepared as the build prepares it, with its features.
struct Prepared {
    mesh: Mesh,
    features: VertexFeatures,
    mm_per_unit: f64,
}

fn prepare(m: Mesh) -> Prepared {
    let p = common::prepared_scan(m);
    let features = compute_features(&p.mesh, &Default::default()).unwrap();
    Prepared {
        mesh: p.mesh,
        features,
        mm_per_unit: p.mm_per_unit,
    }
}

/// A real sample in its frame (+y up, +z toward the viewer).
fn real(rel: &str) -> Mesh {
    common::real_in_canonical_frame(rel)
}

/// The check's verdict on `p` turned by `quarters` in its frame.
fn verdict(p: &Prepared, quarters: u8) -> Option<String> {
    let (m, f) = frame_check::turned(&p.mesh, &p.features, quarters);
    let params = ExpertParams::default();
    let e = expert_landmarks(&m, &f, p.mm_per_unit, &params).unwrap();
    frame_check::check(&m, &f, p.mm_per_unit, &params, &e)
}

#[test]
fn a_face_upside_down_or_on_its_side_is_refused_and_upright_is_not() {
    let p = prepare(common::demo_face(0));
    assert_eq!(verdict(&p, 0), None, "demo face 0 upright");
    let why = verdict(&p, 2).expect("demo face 0 upside down was accepted");
    assert!(why.contains("upside down"), "{why}");
    for q in [1, 3] {
        let why = verdict(&p, q)
            .unwrap_or_else(|| panic!("demo face 0 turned {} degrees was accepted", 90 * q));
        assert!(why.contains("on its side"), "{why}");
    }
}

#[test]
fn no_real_face_is_refused_upright() {
    for rel in [
        "menpo3d/james.obj",
        "meshmonk/DemoFace_10K.obj",
        "meshmonk/Template.obj",
    ] {
        let p = prepare(real(rel));
        assert_eq!(verdict(&p, 0), None, "{rel}");
    }
    for k in 1..=45 {
        let rel = format!("meshmonk/simulated/SIMPOP_{k:02}.obj");
        let p = prepare(real(&rel));
        assert_eq!(verdict(&p, 0), None, "{rel}");
    }
}

#[test]
fn the_turned_features_are_the_features_of_the_turned_mesh() {
    // Normals and principal directions turn with the mesh; curvatures do
    // not change: computing the features of the turned mesh agrees with
    // turning the features.
    let p = prepare(real("meshmonk/simulated/SIMPOP_01.obj"));
    let (m, f) = frame_check::turned(&p.mesh, &p.features, 1);
    let g = compute_features(&m, &Default::default()).unwrap();
    let mut worst_n: f64 = 0.0;
    let mut worst_k: f64 = 0.0;
    for i in 0..m.positions.len() {
        let d = (0..3).map(|k| (f.normals[i][k] - g.normals[i][k]).abs());
        worst_n = worst_n.max(d.fold(0.0, f64::max));
        worst_k = worst_k.max((f.k1[i] - g.k1[i]).abs());
    }
    assert!(worst_n < 1e-9, "normals differ by {worst_n}");
    assert!(worst_k < 1e-9, "curvatures differ by {worst_k}");
}

#[test]
fn the_build_rejects_a_face_upside_down_in_its_frame() {
    let dir = common::tempdir("frame_check_build");
    let scans = dir.join("scans");
    std::fs::create_dir_all(&scans).unwrap();
    let face = common::demo_face(0);
    for (name, sign) in [("upright", 1.0), ("upside_down", -1.0)] {
        // Upside down: x and z negated (a half turn about +y, the front
        // axis of the synthetic faces' frame).
        let mut m = face.clone();
        for p in &mut m.positions {
            *p = [sign * p[0], p[1], sign * p[2]];
        }
        facecorpus::io::write_mesh(&scans.join(format!("face_{name}.off")), &m).unwrap();
    }
    // The reference: the demo generator's, in its own frame.
    let (reference, landmarks) = synth::reference(&SynthOptions {
        reference_vertices: 8_000,
        ..Default::default()
    });
    facecorpus::io::write_mesh(&dir.join("reference.off"), &reference).unwrap();
    facecorpus::io::landmarks::write(
        &dir.join("reference.landmarks.json"),
        facecorpus::frame::Units::Mm,
        &landmarks,
    )
    .unwrap();
    std::fs::write(
        dir.join("recipe.toml"),
        "[corpus]\nname = \"frames\"\nversion = \"0.1.0\"\noutput = \"out\"\n\
         [input]\nfolder = \"scans\"\nglob = \"*.off\"\n\
         [reference]\nmesh = \"reference.off\"\n\
         [landmarks]\nsource = \"detect\"\ntrained = false\n",
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_build-corpus"))
        .arg(dir.join("recipe.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("rejected face_upside_down") && err.contains("upside down"),
        "{err}"
    );
    assert!(!err.contains("rejected face_upright"), "{err}");
    // faces.parquet gives each face's pose, the rejected one's too.
    use arrow::array::{Array, Float64Array, StringArray};
    let file = std::fs::File::open(dir.join("out/faces.parquet")).unwrap();
    let batch = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let col = |n: &str| batch.column(batch.schema().index_of(n).unwrap()).clone();
    let faces = col("face");
    let faces = faces.as_any().downcast_ref::<StringArray>().unwrap();
    let up = col("pose_up_deg");
    let up = up.as_any().downcast_ref::<Float64Array>().unwrap();
    for i in 0..faces.len() {
        assert!(!up.is_null(i), "{}: no pose", faces.value(i));
        match faces.value(i) {
            "face_upright" => assert!(up.value(i) < 10.0, "{}", up.value(i)),
            "face_upside_down" => assert!(up.value(i) > 135.0, "{}", up.value(i)),
            f => panic!("unexpected face {f}"),
        }
    }
}

/// Counts per turn, printed as a table row; returns the false rejections
/// (upright refused) and false acceptances (a turn accepted).
fn row(set: &str, faces: &[(String, Prepared)]) -> (usize, usize) {
    let params = ExpertParams::default();
    let mut upright_refused = 0;
    let mut turned_accepted = 0;
    let mut upright = Vec::new();
    let mut turned_best = Vec::new();
    for (name, p) in faces {
        let cm = frame_check::counts(&p.mesh, &p.features, p.mm_per_unit, &params).unwrap();
        println!(
            "  {name}: {}",
            cm.iter()
                .map(|(n, m)| format!("{n} {}", m.map_or("-".into(), |m| format!("{m:.3}"))))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let c = cm.map(|x| x.0);
        // The face turned by r and declared upright.
        for (r, &declared) in c.iter().enumerate() {
            let refused = verdict(p, r as u8).is_some();
            if r == 0 {
                upright.push(declared);
                if refused {
                    upright_refused += 1;
                    println!("  false rejection: {name}: {}", verdict(p, 0).unwrap());
                }
            } else {
                turned_best.push(declared);
                if !refused {
                    turned_accepted += 1;
                    println!("  accepted turned by {} deg: {name}", 90 * r);
                }
            }
        }
    }
    let range = |v: &[usize]| format!("{} - {}", v.iter().min().unwrap(), v.iter().max().unwrap());
    println!(
        "| {set} | {} | {} | {upright_refused} | {} | {turned_accepted} of {} |",
        faces.len(),
        range(&upright),
        range(&turned_best),
        3 * faces.len()
    );
    (upright_refused, turned_accepted)
}

#[test]
#[ignore]
fn measure_turns() {
    println!("| set | faces | found upright | upright refused | found turned | turned accepted |");
    println!("|---|---:|---|---:|---|---:|");
    let n = |k: usize| {
        if std::env::var_os("FC_QUICK").is_some() {
            k.min(4)
        } else {
            k
        }
    };
    let faces: Vec<_> = (0..n(24))
        .map(|k| (format!("demo {k}"), prepare(common::demo_face(k))))
        .collect();
    row("synthetic, demo recipe (tuning set)", &faces);
    let model = sfm::SurreyModel::load(&common::samples().join("sfm")).unwrap();
    let opts = sfm::SfmDatasetOptions {
        faces: 150,
        ..Default::default()
    };
    let faces: Vec<_> = (0..n(30))
        .map(|k| {
            (
                format!("Surrey {k}"),
                prepare(sfm::dataset_face(&model, k, &opts).unwrap().scan),
            )
        })
        .collect();
    row("Surrey re-scans, sfm recipe (first 30)", &faces);
    let mut faces = vec![(
        "Template".to_string(),
        prepare(real("meshmonk/Template.obj")),
    )];
    for k in 1..=n(45) {
        faces.push((
            format!("SIMPOP {k}"),
            prepare(real(&format!("meshmonk/simulated/SIMPOP_{k:02}.obj"))),
        ));
    }
    row("MeshMonk Template + SIMPOP", &faces);
    let faces = vec![
        ("james".to_string(), prepare(real("menpo3d/james.obj"))),
        (
            "DemoFace".to_string(),
            prepare(real("meshmonk/DemoFace_10K.obj")),
        ),
    ];
    row("real scans: james, DemoFace_10K", &faces);
}
