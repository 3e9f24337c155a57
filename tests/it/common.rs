//! Helpers shared by the integration tests: locating the real sample data,
//! temporary folders, and a scan prepared as the build prepares it.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The sample data folder: `$FACECORPUS_SAMPLES` or `../shared/data`.
/// Panics with a clear message when it is missing (tests never skip).
pub fn samples() -> PathBuf {
    let p = std::env::var_os("FACECORPUS_SAMPLES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    assert!(
        p.join("README.md").is_file(),
        "the real sample data is missing at {}: put ../shared/data beside the checkout or set FACECORPUS_SAMPLES",
        p.display()
    );
    p
}

/// A fresh, empty temporary folder for one test, removed with everything
/// in it when the value is dropped (also when the test fails), so that
/// repeated test runs do not fill the disk.
pub struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A fresh, empty [`TempDir`] for one test.
pub fn tempdir(name: &str) -> TempDir {
    let d = std::env::temp_dir().join(format!("facecorpus-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

/// A real sample (`rel` under [`samples`]) read and put in the canonical
/// frame from its own (+y up, +z toward the viewer, mm: the MeshMonk and
/// menpo3d samples). Panics with the path when it cannot be read.
pub fn real_in_canonical_frame(rel: &str) -> facecorpus::mesh::Mesh {
    let path = samples().join(rel);
    let mut m = facecorpus::io::read_mesh(&path, None, &Default::default())
        .unwrap_or_else(|e| panic!("cannot read the sample {}: {e}", path.display()));
    let f =
        facecorpus::frame::FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0)
            .unwrap();
    for p in &mut m.positions {
        *p = f.apply(*p);
    }
    m
}

/// `m` cleaned, normalised, despiked and smoothed as the build does it
/// (default settings), with its scale.
pub fn prepared_scan(m: facecorpus::mesh::Mesh) -> facecorpus::pipeline::PreparedScan {
    let p = facecorpus::pipeline::prepare_mesh(
        m,
        Default::default(),
        &Default::default(),
        Path::new("x"),
    )
    .unwrap();
    let p = facecorpus::pipeline::despike_stage(p, &Default::default());
    facecorpus::pipeline::smooth_stage(p, &Default::default())
}

/// The mesh of [`prepared_scan`].
pub fn prepared_mesh(m: facecorpus::mesh::Mesh) -> facecorpus::mesh::Mesh {
    prepared_scan(m).mesh
}

/// A demo-recipe synthetic face's scan (65,000 vertices, seed 1).
pub fn demo_face(k: usize) -> facecorpus::mesh::Mesh {
    let opts = facecorpus::synth::SynthOptions {
        scan_vertices: 65_000,
        seed: 1,
        ..Default::default()
    };
    facecorpus::synth::generate_face(k, &opts).unwrap().scan
}

/// A string column of `faces.parquet` (None for null), with the face ids.
pub fn read_faces_str(out: &Path, column: &str) -> Vec<(String, Option<String>)> {
    use arrow::array::Array;
    let file = std::fs::File::open(out.join("faces.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut v = Vec::new();
    for b in reader {
        let b = b.unwrap();
        let s = |name: &str| {
            arrow::compute::cast(
                b.column_by_name(name).unwrap(),
                &arrow::datatypes::DataType::Utf8,
            )
            .unwrap()
        };
        let (ids, col) = (s("face"), s(column));
        let ids = ids
            .as_any()
            .downcast_ref::<arrow::array::StringArray>()
            .unwrap();
        let col = col
            .as_any()
            .downcast_ref::<arrow::array::StringArray>()
            .unwrap();
        for i in 0..b.num_rows() {
            v.push((
                ids.value(i).to_string(),
                (!col.is_null(i)).then(|| col.value(i).to_string()),
            ));
        }
    }
    v
}
