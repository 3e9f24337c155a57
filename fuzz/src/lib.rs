//! What every mesh fuzz target checks: the reader never panics, and a mesh
//! it accepts is whole (finite positions, every index in range, one colour
//! in [0, 1] per vertex, counts in the report that add up) and is read the
//! same way twice.

use facecorpus::io::{self, Format, ReadOptions};
use std::path::Path;

/// Limits small enough that a header announcing millions of vertices is
/// refused at once instead of allocating (the build's limits are larger;
/// the checks that enforce them are the same).
pub fn options() -> ReadOptions {
    ReadOptions {
        max_vertices: 200_000,
        max_triangles: 400_000,
        ..Default::default()
    }
}

/// Parses `bytes` as the file `name` in `format` and checks what is read.
pub fn check_mesh(bytes: &[u8], name: &str, format: Format) {
    // A folder that does not exist: an OBJ's `mtllib` finds nothing.
    let path = Path::new("/nonexistent-facecorpus-fuzz").join(name);
    let opts = options();
    let first = io::parse_mesh_with_report(bytes, &path, Some(format), &opts);
    let Ok((mesh, report)) = first else { return };
    let n = mesh.n_vertices();
    assert!(n <= opts.max_vertices, "{n} vertices past the limit");
    assert!(mesh.n_triangles() <= opts.max_triangles);
    for p in &mesh.positions {
        assert!(p.iter().all(|c| c.is_finite()), "non-finite position {p:?}");
    }
    for t in &mesh.triangles {
        assert!(t.iter().all(|&i| (i as usize) < n), "triangle {t:?} of {n} vertices");
    }
    if let Some(c) = &mesh.colors {
        assert_eq!(c.len(), n, "colours per vertex");
        for x in c.iter().flatten() {
            assert!((0.0..=1.0).contains(x), "colour {x}");
        }
    }
    assert!(report.dropped_faces <= report.file_faces);
    assert!(report.polygons <= report.file_faces);
    assert_eq!(report.format, Some(format));
    let again = io::parse_mesh_with_report(bytes, &path, Some(format), &opts)
        .expect("accepted once, refused the second time");
    assert!(again.0 == mesh && again.1 == report, "read differently twice");
}
