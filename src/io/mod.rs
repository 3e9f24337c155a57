//! Reading and writing scans, meshes and landmark files.
//!
//! One file per format, each usable on its own:
//! [`bjut`] (the BJUT-3D text export, `schemas/bjut-text.md`),
//! [`off`] (OFF and COFF), [`obj`] (Wavefront OBJ, materials through
//! `tobj`, texture colours sampled at the UVs), [`ply`] (ASCII and binary
//! little-endian), [`landmarks`] (the JSON landmark files,
//! `schemas/landmarks.md`) and [`npy`] (NumPy arrays, for shape models). Readers keep the vertex order of the file and
//! return positions exactly as written (no frame or unit conversion; see
//! [`crate::frame`]). Every reader checks header counts against
//! [`ReadOptions`] limits and the file size before allocating.

pub mod bjut;
pub mod landmarks;
pub mod npy;
pub mod obj;
pub mod off;
pub mod ply;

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
    /// OFF or COFF.
    Off,
    /// Wavefront OBJ.
    Obj,
    /// PLY, ASCII or binary little-endian.
    Ply,
}

impl Format {
    /// The format implied by a file's extension (`.txt`/`.bjut` → BJUT,
    /// `.off`, `.obj`, `.ply`), case-insensitive.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "txt" | "bjut" => Some(Format::Bjut),
            "off" | "coff" => Some(Format::Off),
            "obj" => Some(Format::Obj),
            "ply" => Some(Format::Ply),
            _ => None,
        }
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
    let format = resolve_format(path, format)?;
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_mesh(&bytes, path, Some(format), opts)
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
    let mesh = match resolve_format(path, format)? {
        Format::Bjut => bjut::parse(bytes, path, opts)?,
        Format::Off => off::parse(bytes, path, opts)?,
        Format::Obj => obj::parse(bytes, path, opts)?,
        Format::Ply => ply::parse(bytes, path, opts)?,
    };
    mesh.validate(&path.display().to_string())?;
    Ok(mesh)
}

fn resolve_format(path: &Path, format: Option<Format>) -> Result<Format> {
    format.or_else(|| Format::from_path(path)).ok_or_else(|| {
        Error::format(
            path,
            crate::error::Location::File,
            "a file ending in .txt or .bjut (BJUT text), .off, .obj or .ply",
            format!("extension {:?}", path.extension().unwrap_or_default()),
            "rename the file or set `input.format` in the recipe",
        )
    })
}

/// Writes `mesh` in the format its extension implies (`.off`, `.obj`, `.ply`,
/// `.txt`/`.bjut`), to a temporary name first and then renamed.
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<()> {
    let format = Format::from_path(path).ok_or_else(|| {
        Error::invalid(
            path.display().to_string(),
            "cannot tell the output format: use a name ending in .off, .obj, .ply or .txt",
        )
    })?;
    let bytes = match format {
        Format::Bjut => bjut::to_bytes(mesh),
        Format::Off => off::to_bytes(mesh),
        Format::Obj => obj::to_bytes(mesh),
        Format::Ply => ply::to_bytes(mesh),
    };
    write_atomic(path, &bytes)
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
    let tmp = path.with_file_name(format!(".{name}.{n}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}
