//! Reading and writing scans, meshes and landmark files.
//!
//! One file per format, each usable on its own:
//! [`bjut`] (the BJUT-3D text export, `schemas/bjut-text.md`),
//! [`off`] (OFF and its variants: COFF, NOFF, STOFF, 4OFF, nOFF ...),
//! [`obj`] (Wavefront OBJ, materials through `tobj`, texture colours
//! sampled at the UVs), [`ply`] (ASCII, binary little- and big-endian, any
//! element layout), [`stl`] (ASCII and binary), [`landmarks`] (the JSON
//! landmark files, `schemas/landmarks.md`), [`npy`] (NumPy arrays, for
//! shape models), [`npz`] (NumPy archives, the corpus's shape model,
//! written and read) and [`parquet`] (the corpus's tables: columns, a
//! streaming writer); the text readers share `text` (numbered lines,
//! located number parsing, read limits). Readers keep the vertex order of the file and return
//! positions exactly as written (no frame or unit conversion; see
//! [`crate::frame`]; STL, which repeats every corner, merges equal corners
//! into the first one). Every reader checks header counts against
//! [`ReadOptions`] limits and the file size before allocating.
//!
//! Readers are as tolerant as the formats allow and as strict as broken
//! data needs: a defect confined to optional data (a colour, a normal, a
//! texture coordinate, one face with fewer than three vertices) drops that
//! data and says so in the [`ReadReport`] ([`read_mesh_with_report`]); a
//! defect in positions or topology (truncation, a non-finite position, an
//! index out of range, a malformed line) refuses the file with an error
//! that names the place.

pub mod bjut;
pub mod landmarks;
pub mod npy;
pub mod npz;
pub mod obj;
pub mod off;
pub mod parquet;
pub mod ply;
pub mod stl;
#[cfg(test)]
pub(crate) mod test_support;
mod text;

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The mesh formats facecorpus reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// The BJUT-3D text export (`schemas/bjut-text.md`).
    Bjut,
    /// OFF and its variants (COFF, NOFF, STOFF, 4OFF, nOFF ...).
    Off,
    /// Wavefront OBJ.
    Obj,
    /// PLY: ASCII, binary little- or big-endian.
    Ply,
    /// STL: ASCII or binary.
    Stl,
}

impl Format {
    /// The format implied by a file's extension (`.txt`/`.bjut` → BJUT,
    /// `.off` and its variants, `.obj`, `.ply`, `.stl`), case-insensitive.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "txt" | "bjut" => Some(Format::Bjut),
            "off" | "coff" | "noff" | "cnoff" | "stoff" => Some(Format::Off),
            "obj" => Some(Format::Obj),
            "ply" => Some(Format::Ply),
            "stl" => Some(Format::Stl),
            _ => None,
        }
    }

    /// The format's name as the recipe writes it (`bjut`, `off`, `obj`, `ply`, `stl`).
    pub fn name(self) -> &'static str {
        match self {
            Format::Bjut => "bjut",
            Format::Off => "off",
            Format::Obj => "obj",
            Format::Ply => "ply",
            Format::Stl => "stl",
        }
    }
}

/// What a reader found in a file, what it kept and what it dropped.
///
/// Returned beside the mesh by [`read_mesh_with_report`]. The counts are the
/// file's; the mesh's own are [`Mesh::n_vertices`] and [`Mesh::n_triangles`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReadReport {
    /// The format read.
    pub format: Option<Format>,
    /// The variant the file declares: `BJUT text`, `OFF`, `COFF`, `CNOFF`,
    /// `STOFF` ..., `OBJ`, `PLY ascii`, `PLY binary little-endian`, `PLY
    /// binary big-endian`, `STL ascii`, `STL binary`.
    pub variant: String,
    /// Vertices the file holds (STL: three corners per facet, before merging).
    pub file_vertices: u64,
    /// Faces the file holds (triangles and polygons, dropped ones included).
    pub file_faces: u64,
    /// Faces with more than three vertices, fan-triangulated around their first.
    pub polygons: u64,
    /// Faces dropped because they have fewer than three vertices.
    pub dropped_faces: u64,
    /// STL: corners merged into an earlier corner with the same coordinates.
    pub merged_vertices: u64,
    /// Where the mesh's per-vertex colours come from (None: the mesh has
    /// none; `warnings` says when the file's were dropped).
    pub colors: Option<String>,
    /// The normals the file holds (None: none, or dropped). Normals are not
    /// kept: every stage computes its own from the triangles.
    pub normals: Option<String>,
    /// The texture coordinates the file holds (None: none, or dropped).
    pub texture_coordinates: Option<String>,
    /// Texture images the file names (OBJ `map_Kd`, PLY `comment TextureFile`).
    pub textures: Vec<String>,
    /// Data the format allows and facecorpus does not keep, by design (face
    /// colours, edges, per-facet attributes ...).
    pub ignored: Vec<String>,
    /// Data dropped because it was broken, each with the place in the file
    /// and what was dropped.
    pub warnings: Vec<String>,
}

/// Warnings collected while reading: one entry per kind of defect, with
/// the first occurrence's place and message and how many there were.
#[derive(Debug, Default)]
pub(crate) struct Warnings {
    items: Vec<(&'static str, String, u64)>,
}

impl Warnings {
    /// Notes a defect of kind `key`; `message` (place included) is built
    /// only for the first of its kind.
    pub(crate) fn add(&mut self, key: &'static str, message: impl FnOnce() -> String) {
        match self.items.iter_mut().find(|w| w.0 == key) {
            Some(w) => w.2 += 1,
            None => self.items.push((key, message(), 1)),
        }
    }

    /// True when a defect of kind `key` was noted.
    pub(crate) fn has(&self, key: &str) -> bool {
        self.items.iter().any(|w| w.0 == key)
    }

    /// The messages, in the order of their first occurrence; a kind seen
    /// more than once says how many more.
    pub(crate) fn into_messages(self) -> Vec<String> {
        self.items
            .into_iter()
            .map(|(_, m, n)| match n {
                1 => m,
                n => format!("{m} (and {} more like it)", n - 1),
            })
            .collect()
    }
}

/// Index base of a BJUT file's triangle section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IndexBase {
    /// Decide from the indices: 1-based when no index is 0 and the largest
    /// equals the vertex count, else 0-based.
    #[default]
    Auto,
    /// Indices start at 0.
    Zero,
    /// Indices start at 1.
    One,
}

/// Options and limits for readers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadOptions {
    /// Index base for BJUT text files.
    pub index_base: IndexBase,
    /// The most vertices a file may announce.
    pub max_vertices: usize,
    /// The most triangles a file may announce.
    pub max_triangles: usize,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            index_base: IndexBase::Auto,
            max_vertices: 5_000_000,
            max_triangles: 10_000_000,
        }
    }
}

/// Reads a mesh in `format`, or in the format its extension implies.
pub fn read_mesh(path: &Path, format: Option<Format>, opts: &ReadOptions) -> Result<Mesh> {
    read_mesh_with_report(path, format, opts).map(|(m, _)| m)
}

/// [`read_mesh`], also saying what was read, kept and dropped.
pub fn read_mesh_with_report(
    path: &Path,
    format: Option<Format>,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    let format = resolve_format(path, format)?;
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_mesh_with_report(&bytes, path, Some(format), opts)
}

/// Parses the bytes of a mesh file (already read, e.g. to hash them) in
/// `format`, or in the format the extension of `path` implies; `path` names
/// the file in errors and locates an OBJ's material and texture.
pub fn parse_mesh(
    bytes: &[u8],
    path: &Path,
    format: Option<Format>,
    opts: &ReadOptions,
) -> Result<Mesh> {
    parse_mesh_with_report(bytes, path, format, opts).map(|(m, _)| m)
}

/// [`parse_mesh`], also saying what was read, kept and dropped.
pub fn parse_mesh_with_report(
    bytes: &[u8],
    path: &Path,
    format: Option<Format>,
    opts: &ReadOptions,
) -> Result<(Mesh, ReadReport)> {
    let format = resolve_format(path, format)?;
    let (mesh, mut report) = match format {
        Format::Bjut => bjut::parse_with_report(bytes, path, opts)?,
        Format::Off => off::parse_with_report(bytes, path, opts)?,
        Format::Obj => obj::parse_with_report(bytes, path, opts)?,
        Format::Ply => ply::parse_with_report(bytes, path, opts)?,
        Format::Stl => stl::parse_with_report(bytes, path, opts)?,
    };
    mesh.validate(&path.display().to_string())?;
    report.format = Some(format);
    Ok((mesh, report))
}

fn resolve_format(path: &Path, format: Option<Format>) -> Result<Format> {
    format.or_else(|| Format::from_path(path)).ok_or_else(|| {
        Error::format(
            path,
            crate::error::Location::File,
            "a file ending in .txt or .bjut (BJUT text), .off, .obj, .ply or .stl",
            format!("extension {:?}", path.extension().unwrap_or_default()),
            "rename the file or set `input.format` in the recipe",
        )
    })
}

/// Writes `mesh` in the format its extension implies (`.off`, `.obj`, `.ply`,
/// `.txt`/`.bjut`), to a temporary name first and then renamed. STL is not
/// written: it repeats every corner, so it cannot keep a vertex order
/// (unused vertices and equal positions would not survive a round trip).
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<()> {
    let format = Format::from_path(path).ok_or_else(|| {
        Error::setting(
            path.display().to_string(),
            "cannot tell the output format: use a name ending in .off, .obj, .ply or .txt",
        )
    })?;
    let bytes = match format {
        Format::Bjut => bjut::to_bytes(mesh),
        Format::Off => off::to_bytes(mesh),
        Format::Obj => obj::to_bytes(mesh),
        Format::Ply => ply::to_bytes(mesh),
        Format::Stl => {
            return Err(Error::setting(
                path.display().to_string(),
                "STL cannot keep the vertex order of a mesh: write .off, .obj or .ply",
            ))
        }
    };
    write_atomic(path, &bytes)
}

/// This machine's name as it appears in temporary file names: its host
/// name reduced to ASCII letters, digits and `-` (`host` when it has none;
/// a name of digits alone gets an `h` in front, so that it is never taken
/// for a write counter).
pub fn host_tag() -> &'static str {
    static TAG: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TAG.get_or_init(|| {
        let raw = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .or_else(|_| std::fs::read_to_string("/etc/hostname"))
            .ok()
            .or_else(|| std::env::var("HOSTNAME").ok())
            .unwrap_or_default();
        let t: String = raw
            .trim()
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
            .take(64)
            .collect();
        if t.is_empty() {
            "host".into()
        } else if t.bytes().all(|b| b.is_ascii_digit()) {
            format!("h{t}")
        } else {
            t
        }
    })
}

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so that readers never see a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(d) = dir {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // One temporary name per write (not just per process): two threads
    // writing the same content-addressed cache entry must not share it.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // The host too: on a shared file system two machines' processes may
    // have the same pid (`corpus::own::remove_stale_tmp` reads both).
    let tmp = path.with_file_name(format!(
        ".{name}.{n}.{}.tmp{}",
        host_tag(),
        std::process::id()
    ));
    {
        let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}
