//! What the readers' tests share (compiled for tests only): one reader
//! under test with the file name its errors must carry, and the checks
//! every reader passes: counts beyond the read limits refused at their
//! line, binary garbage refused at its byte, and every prefix of a good
//! file parsed without a panic.

use super::ReadOptions;
use crate::error::Result;
use crate::mesh::Mesh;
use std::path::Path;

/// A reader's `parse`.
pub(crate) type Parse = fn(&[u8], &Path, &ReadOptions) -> Result<Mesh>;

/// One reader under test.
pub(crate) struct Reader {
    /// Its `parse` function.
    pub(crate) parse: Parse,
    /// The file name its errors are given and must name.
    pub(crate) path: &'static str,
}

impl Reader {
    /// The error of parsing `bytes` with `opts`, checked to name the file
    /// and to contain each of `needles`.
    pub(crate) fn refuses(&self, bytes: &[u8], opts: &ReadOptions, needles: &[&str]) -> String {
        let e = (self.parse)(bytes, Path::new(self.path), opts)
            .expect_err("expected an error")
            .to_string();
        assert!(e.contains(self.path), "no path in: {e}");
        for n in needles {
            assert!(e.contains(n), "no `{n}` in: {e}");
        }
        e
    }

    /// `good` is refused with `max_vertices = v.0` naming `v.1` (its line)
    /// and `max_vertices`, and with `max_triangles = t.0` naming `t.1` and
    /// `max_triangles` (or `t.2` when given: a reader that says
    /// `triangulation`).
    pub(crate) fn over_limits(&self, good: &[u8], v: (usize, &str), t: (usize, &str, &str)) {
        let o = ReadOptions {
            max_vertices: v.0,
            ..Default::default()
        };
        self.refuses(good, &o, &[v.1, "max_vertices"]);
        let o = ReadOptions {
            max_triangles: t.0,
            ..Default::default()
        };
        self.refuses(good, &o, &[t.1, t.2]);
    }

    /// Invalid UTF-8 (`utf8.0`) is refused at byte `utf8.1`, a NUL byte
    /// (`nul.0`) at byte `nul.1`.
    pub(crate) fn refuses_garbage(&self, utf8: (&[u8], u64), nul: (&[u8], u64)) {
        let o = ReadOptions::default();
        self.refuses(utf8.0, &o, &[&format!("byte {}", utf8.1), "UTF-8"]);
        self.refuses(nul.0, &o, &[&format!("byte {}", nul.1), "NUL"]);
    }

    /// Every prefix of `good` parses to a mesh or an error, never a panic.
    pub(crate) fn every_prefix(&self, good: &[u8]) {
        for cut in 0..good.len() {
            let _ = (self.parse)(&good[..cut], Path::new(self.path), &ReadOptions::default());
        }
    }
}
