//! `build-corpus info SCAN`: what the readers make of one mesh file.
//!
//! Reads the file as the build does (the format from its extension, the
//! default read limits) and says what was read: the format and its variant,
//! the vertex, triangle and polygon counts, colours, texture, normals, the
//! bounding box in the file's units (and in mm with `--units`), what the
//! reader ignores by design and what it dropped and why; with `--frame`,
//! the frame the search of `up = "auto"` finds for it (the axes to declare
//! in a recipe). `--json` prints the same as one JSON object. A file the
//! reader refuses is an error.

use facecorpus::frame::Units;
use facecorpus::io::{self, ReadReport};
use facecorpus::landmarks::pose::{self, FrameFound};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Bounds {
    /// Smallest x, y, z.
    pub min: [f64; 3],
    /// Largest x, y, z.
    pub max: [f64; 3],
    /// max - min.
    pub size: [f64; 3],
}

impl Bounds {
    fn scaled(self, s: f64) -> Bounds {
        Bounds {
            min: self.min.map(|x| x * s),
            max: self.max.map(|x| x * s),
            size: self.size.map(|x| x * s),
        }
    }
}

/// What `info` says about a file.
#[derive(Debug, Clone, Serialize)]
pub struct Info {
    /// The file.
    pub path: String,
    /// Vertices of the mesh read.
    pub vertices: usize,
    /// Triangles of the mesh read (polygons triangulated).
    pub triangles: usize,
    /// What the reader read, kept and dropped.
    #[serde(flatten)]
    pub read: ReadReport,
    /// The bounding box in the file's units (None: no vertices).
    pub bounds: Option<Bounds>,
    /// The units given with `--units`.
    pub units: Option<Units>,
    /// The bounding box in mm (with `--units`).
    pub bounds_mm: Option<Bounds>,
    /// The frame the search finds (with `--frame`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<FrameFound>,
}

/// Reads `path` and describes it; with `frame`, also runs the frame search
/// on it, cleaned as the build cleans it, in `units` (mm when None).
pub fn info(path: &Path, units: Option<Units>, frame: bool) -> facecorpus::error::Result<Info> {
    let (mesh, read) = io::read_mesh_with_report(path, None, &io::ReadOptions::default())?;
    let found = if frame {
        let mm = units.unwrap_or(Units::Mm).mm();
        let mut m = mesh.clone();
        for p in &mut m.positions {
            *p = p.map(|c| c * mm);
        }
        let prepared =
            facecorpus::pipeline::prepare_mesh(m, Default::default(), &Default::default(), path)?;
        let normals = prepared.mesh.vertex_normals();
        Some(
            pose::estimate_frame(&prepared.mesh, &normals).ok_or_else(|| {
                facecorpus::error::Error::input(
                    path.display().to_string(),
                    format!(
                        "the frame search needs at least 100 vertices after cleaning, not {}",
                        prepared.mesh.n_vertices()
                    ),
                )
            })?,
        )
    } else {
        None
    };
    let bounds = mesh.bounds().map(|(lo, hi)| Bounds {
        min: lo,
        max: hi,
        size: [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]],
    });
    Ok(Info {
        path: path.display().to_string(),
        vertices: mesh.n_vertices(),
        triangles: mesh.n_triangles(),
        bounds_mm: units.and_then(|u| bounds.map(|b| b.scaled(u.mm()))),
        units,
        read,
        bounds,
        frame: found,
    })
}

/// A box as `x a to b, y ..., z ...; size u x v x w`.
fn bounds_text(b: &Bounds) -> String {
    let g = |x: f64| {
        format!("{x:.6}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    };
    format!(
        "x {} to {}, y {} to {}, z {} to {}; size {} x {} x {}",
        g(b.min[0]),
        g(b.max[0]),
        g(b.min[1]),
        g(b.max[1]),
        g(b.min[2]),
        g(b.max[2]),
        g(b.size[0]),
        g(b.size[1]),
        g(b.size[2])
    )
}

/// The text `info` prints.
pub fn text(i: &Info) -> String {
    let r = &i.read;
    let mut s = format!("{}: {}\n", i.path, r.variant);
    let _ = writeln!(
        s,
        "  vertices   {}{}",
        i.vertices,
        if r.merged_vertices > 0 {
            format!(
                " ({} facet corners in the file, {} merged into an equal earlier corner)",
                r.file_vertices, r.merged_vertices
            )
        } else if r.file_vertices != i.vertices as u64 {
            format!(" ({} in the file)", r.file_vertices)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        s,
        "  triangles  {} from {} faces ({} polygons triangulated, {} faces dropped)",
        i.triangles, r.file_faces, r.polygons, r.dropped_faces
    );
    let or_none = |x: &Option<String>| x.clone().unwrap_or_else(|| "none".into());
    let _ = writeln!(s, "  colours    {}", or_none(&r.colors));
    let _ = writeln!(
        s,
        "  normals    {}",
        match &r.normals {
            Some(n) => format!("{n}; not kept (the stages compute their own)"),
            None => "none".into(),
        }
    );
    let _ = writeln!(
        s,
        "  texture    coordinates {}; images {}",
        or_none(&r.texture_coordinates),
        if r.textures.is_empty() {
            "none".to_string()
        } else {
            r.textures.join(", ")
        }
    );
    match &i.bounds {
        Some(b) => {
            let _ = writeln!(s, "  bounds     {} (file units)", bounds_text(b));
        }
        None => {
            let _ = writeln!(s, "  bounds     none (no vertices)");
        }
    }
    if let (Some(b), Some(u)) = (&i.bounds_mm, i.units) {
        let u = format!("{u:?}").to_lowercase();
        let _ = writeln!(s, "  in mm      {} (--units {u})", bounds_text(b));
    }
    if let Some(f) = &i.frame {
        let _ = writeln!(
            s,
            "  frame      up {}, front {}: an average face fits it so, its up {:.0} degrees from {} (declare up = \"{}\", front = \"{}\", or use up = \"auto\")",
            f.up, f.front, f.up_off_deg, f.up, f.up, f.front
        );
    }
    if !r.ignored.is_empty() {
        let _ = writeln!(s, "  ignored    {}", r.ignored.join("; "));
    }
    if r.warnings.is_empty() {
        let _ = writeln!(s, "  dropped    nothing");
    } else {
        let _ = writeln!(s, "  dropped    {} warning(s):", r.warnings.len());
        for w in &r.warnings {
            let _ = writeln!(s, "    {w}");
        }
    }
    s
}
