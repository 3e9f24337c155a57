//! Where a score's answers come from and how a submission is read: the
//! target (a release, its sealed part, or a corpus), the faces of the
//! split with their input frames, the registered shapes row group by row
//! group, the landmark tables, and each face's submitted files with their
//! size check.

use super::{Split, SubmissionFrame, TargetInfo};
use crate::anatomy::{LandmarkName, Landmarks};
use crate::error::{Error, Result};
use crate::frame::{FrameTransform, SignedAxis};
use crate::mesh::{self, Mesh};
use crate::published::read::{self, Columns};
use arrow::array::{Array, Float32Array, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A located target: where its corpus and its answers are, and what it is.
pub(super) struct Target {
    pub(super) info: TargetInfo,
    /// The corpus folder (faces, manifest, reference, regions).
    pub(super) corpus: PathBuf,
    /// The table of registered shapes, one row group per face.
    pub(super) shapes: PathBuf,
    /// The landmarks table.
    pub(super) landmarks: PathBuf,
    /// Whose row groups `shapes` holds: every registered face, or only the
    /// train split's (a release whose test split is withheld, without its
    /// sealed part).
    pub(super) train_only: bool,
}

pub(super) fn locate(dir: &Path, split: Split, sealed: Option<&Path>) -> Result<Target> {
    let inner = dir.join("corpus");
    if inner.join("manifest.json").is_file() && dir.join("manifest.json").is_file() {
        let p = dir.join("manifest.json");
        let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
        let m: crate::published::manifest::ReleaseManifest = serde_json::from_slice(&bytes)
            .map_err(|e| {
                Error::input(
                    p.display().to_string(),
                    format!(
                        "not a release manifest ({e}); give a release folder or a corpus folder"
                    ),
                )
            })?;
        let info = TargetInfo {
            kind: "release".into(),
            name: m.name.clone(),
            version: m.version.clone(),
            manifest_blake3: blake3::hash(&bytes).to_hex().to_string(),
        };
        let Some(expected) = &m.sealed_manifest_blake3 else {
            return Ok(Target {
                info,
                shapes: inner.join("shapes.parquet"),
                landmarks: inner.join("landmarks.parquet"),
                corpus: inner,
                train_only: false,
            });
        };
        let sdir = sealed.map_or_else(
            || crate::published::manifest::sealed_dir(dir),
            Path::to_path_buf,
        );
        if sdir.is_dir() {
            crate::published::manifest::read_sealed(dir, &sdir, expected)?;
            return Ok(Target {
                info,
                shapes: sdir.join("corpus/shapes.parquet"),
                landmarks: sdir.join("corpus/landmarks.parquet"),
                corpus: inner,
                train_only: false,
            });
        }
        if split == Split::Train {
            return Ok(Target {
                info,
                shapes: dir.join("data/shapes/train.parquet"),
                landmarks: dir.join("data/landmarks/train.parquet"),
                corpus: inner,
                train_only: true,
            });
        }
        return Err(Error::setting(
            dir.display().to_string(),
            format!(
                "release {} withholds its test split's answers and its sealed part is not at {}: give --sealed DIR (the {}{} folder, kept by whoever made the release), or score --split train",
                m.version,
                sdir.display(),
                m.version,
                crate::published::manifest::SEALED_SUFFIX
            ),
        ));
    }
    if !dir.join("manifest.json").is_file() {
        return Err(Error::input(
            dir.display().to_string(),
            "no manifest.json here: give a release folder (releases/X.Y.Z) or a corpus folder ([corpus] output)",
        ));
    }
    let (m, h) = read::manifest(dir)?;
    Ok(Target {
        info: TargetInfo {
            kind: "corpus".into(),
            name: m.name,
            version: m.version,
            manifest_blake3: h,
        },
        corpus: dir.to_path_buf(),
        shapes: dir.join("shapes.parquet"),
        landmarks: dir.join("landmarks.parquet"),
        train_only: false,
    })
}

/// One registered face of the corpus, in `faces.parquet` order.
pub(super) struct Face {
    pub(super) id: String,
    /// Its index among the registered faces (its row group in `shapes.parquet`).
    pub(super) ok_index: usize,
    pub(super) frame: FrameTransform,
}

/// Extensions a submitted mesh may have, in the order they are looked for.
const MESH_EXTENSIONS: [&str; 4] = ["off", "obj", "ply", "stl"];

/// The faces to score, with the transform from each one's input frame;
/// `train_only`: the shapes table holds only the train split's faces.
pub(super) fn faces(corpus: &Path, split: Split, train_only: bool) -> Result<Vec<Face>> {
    let fp = corpus.join("faces.parquet");
    let t = Columns::read(&fp, &[])?;
    let (id, sp, status) = (t.text("face")?, t.text("split")?, t.text("status")?);
    let found = if t.has("frame") {
        t.str("frame")?
    } else {
        vec![None; t.len()]
    };
    let (m, _) = read::manifest(corpus)?;
    let input = &m.parameters["input"];
    let rows: Option<[[f64; 3]; 3]> = serde_json::from_value(input["frame_rows"].clone()).ok();
    let mm = input["mm_per_unit"].as_f64().unwrap_or(1.0);
    let declared = FrameTransform {
        rows: rows.unwrap_or(FrameTransform::identity().rows),
        mm_per_unit: mm,
    };
    let mut out = Vec::new();
    let mut ok_index = 0;
    for i in 0..t.len() {
        if status[i] != "ok" || (train_only && sp[i] != "train") {
            continue;
        }
        if split.takes(&sp[i]) {
            let frame = match &found[i] {
                Some(f) => frame_of(f, mm).map_err(|e| {
                    Error::input(fp.display().to_string(), format!("face {}: {e}", id[i]))
                })?,
                None => declared,
            };
            out.push(Face {
                id: id[i].clone(),
                ok_index,
                frame,
            });
        }
        ok_index += 1;
    }
    if out.is_empty() {
        return Err(Error::input(
            fp.display().to_string(),
            format!(
                "no registered face in the {} split: nothing to score (try --split all)",
                serde_json::to_value(split)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default()
            ),
        ));
    }
    Ok(out)
}

/// The transform of a found frame written `up/front` (`faces.parquet`'s `frame`).
pub(super) fn frame_of(s: &str, mm: f64) -> std::result::Result<FrameTransform, String> {
    let (u, f) = s
        .split_once('/')
        .ok_or_else(|| format!("frame `{s}` is not up/front"))?;
    let up: SignedAxis = u.parse()?;
    let front: SignedAxis = f.parse()?;
    FrameTransform::new(up, front, mm).map_err(|e| e.into_message())
}

/// The registered vertices of the `k`-th registered face and which lie
/// over the scan.
pub(super) fn shape(p: &Path, k: usize, id: &str) -> Result<(Vec<[f64; 3]>, Vec<bool>)> {
    let bad = |m: String| Error::input(p.display().to_string(), m);
    let f = std::fs::File::open(p).map_err(|e| Error::io(p, e))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| {
        bad(format!(
            "cannot read this Parquet table ({e}); rebuild the corpus"
        ))
    })?;
    if k >= b.metadata().num_row_groups() {
        return Err(bad(format!(
            "has {} row groups, but face {id} is registered face {}; rebuild the corpus",
            b.metadata().num_row_groups(),
            k + 1
        )));
    }
    let schema = b.schema().clone();
    let names = ["face", "x", "y", "z", "distance_mm"];
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            schema
                .index_of(n)
                .map_err(|_| bad(format!("no column `{n}` (schemas/tables.md)")))
        })
        .collect::<Result<_>>()?;
    let mask = ProjectionMask::roots(b.parquet_schema(), idx);
    let reader = b
        .with_row_groups(vec![k])
        .with_projection(mask)
        .build()
        .map_err(|e| bad(e.to_string()))?;
    let (mut pos, mut over) = (Vec::new(), Vec::new());
    for batch in reader {
        let batch = batch.map_err(|e| bad(e.to_string()))?;
        let col = |n: &str| batch.column_by_name(n).cloned();
        let faces = col("face")
            .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned())
            .ok_or_else(|| bad("column `face` is not a string".into()))?;
        if faces.len() > 0 && faces.value(0) != id {
            return Err(bad(format!(
                "row group {k} holds face {}, not {id}; rebuild the corpus",
                faces.value(0)
            )));
        }
        let f32s: Vec<Float32Array> = ["x", "y", "z", "distance_mm"]
            .iter()
            .map(|n| {
                col(n)
                    .and_then(|c| c.as_any().downcast_ref::<Float32Array>().cloned())
                    .ok_or_else(|| bad(format!("column `{n}` is not f32 (schemas/tables.md)")))
            })
            .collect::<Result<_>>()?;
        for i in 0..batch.num_rows() {
            pos.push([0, 1, 2].map(|c| f32s[c].value(i) as f64));
            over.push(!f32s[3].is_null(i));
        }
    }
    Ok((pos, over))
}

/// The landmarks of every face in the landmarks table at `p` (a corpus's
/// `landmarks.parquet`) whose `origin` is `origin` (`file`, `detected` or
/// `registered`); empty when there is no such table.
pub fn landmarks_table(p: &Path, origin: &str) -> Result<BTreeMap<String, Landmarks>> {
    let mut out: BTreeMap<String, Landmarks> = BTreeMap::new();
    if !p.is_file() {
        return Ok(out);
    }
    let t = Columns::read(p, &["face", "landmark", "origin", "x", "y", "z"])?;
    let (f, l, o) = (t.text("face")?, t.text("landmark")?, t.text("origin")?);
    let (x, y, z) = (t.f64("x")?, t.f64("y")?, t.f64("z")?);
    for i in 0..t.len() {
        if o[i] != origin {
            continue;
        }
        let (Some(x), Some(y), Some(z)) = (x[i], y[i], z[i]) else {
            continue;
        };
        let name: LandmarkName = serde_json::from_value(serde_json::Value::String(l[i].clone()))
            .map_err(|_| {
                Error::input(
                    p.display().to_string(),
                    format!("unknown landmark `{}`", l[i]),
                )
            })?;
        out.entry(f[i].clone()).or_default().insert(name, [x, y, z]);
    }
    Ok(out)
}

/// The submitted mesh of `face`, in the corpus frame.
pub(super) fn submitted_mesh(
    dir: &Path,
    face: &Face,
    frame: SubmissionFrame,
) -> Result<(Mesh, String)> {
    let Some((path, rel)) = MESH_EXTENSIONS.iter().find_map(|e| {
        let rel = format!("{}.{e}", face.id);
        let p = dir.join(&rel);
        p.is_file().then_some((p, rel))
    }) else {
        return Err(missing_file(dir, &face.id, "mesh"));
    };
    let mut m = crate::io::read_mesh(&path, None, &Default::default())?;
    if frame == SubmissionFrame::Input {
        for p in &mut m.positions {
            *p = face.frame.apply(*p);
        }
    }
    Ok((m, rel))
}

/// The submitted landmarks of `face`, in the corpus frame.
pub(super) fn submitted_landmarks(
    dir: &Path,
    face: &Face,
    frame: SubmissionFrame,
) -> Result<(Landmarks, String)> {
    let rel = format!("{}.landmarks.json", face.id);
    let p = dir.join(&rel);
    if !p.is_file() {
        return Err(missing_file(dir, &face.id, "landmarks"));
    }
    let rows = match frame {
        SubmissionFrame::Corpus => FrameTransform::identity(),
        SubmissionFrame::Input => face.frame,
    };
    Ok((crate::pipeline::read_landmarks(&p, &rows)?, rel))
}

fn missing_file(dir: &Path, id: &str, what: &str) -> Error {
    let expected = if what == "mesh" {
        format!("{id}.off (or .obj, .ply, .stl)")
    } else {
        format!("{id}.landmarks.json")
    };
    Error::input(
        dir.display().to_string(),
        format!("the submission has no {what} for face {id}: expected {expected}; every scored face needs one (--split picks the faces)"),
    )
}

/// Refuses a mesh whose size is far from the face's: a submission in
/// metres or centimetres, or in the wrong frame's units.
pub(super) fn check_units(
    sub: &[[f64; 3]],
    face: &[[f64; 3]],
    file: &str,
    frame: SubmissionFrame,
) -> Result<()> {
    let diag = |p: &[[f64; 3]]| {
        Mesh::new(p.to_vec(), Vec::new())
            .bounds()
            .map_or(0.0, |(lo, hi)| mesh::norm(mesh::sub(hi, lo)))
    };
    let (a, b) = (diag(sub), diag(face));
    let r = a / b;
    if !(r > 0.2 && r < 5.0) {
        let hint = if (r - 0.001).abs() < 0.0005 {
            " (it looks like metres)"
        } else if (r - 0.1).abs() < 0.05 {
            " (it looks like centimetres)"
        } else {
            ""
        };
        let want = match frame {
            SubmissionFrame::Corpus => "millimetres in the corpus frame",
            SubmissionFrame::Input => "the scan's own units (--frame input)",
        };
        return Err(Error::input(
            file.to_string(),
            format!("the mesh is {a:.3} across, the face {b:.1} mm{hint}: write it in {want}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn found_frames_parse() {
        let t = frame_of("+y/+z", 10.0).unwrap();
        assert_eq!(t.apply([0.0, 1.0, 0.0]), [0.0, 0.0, 10.0]);
        assert!(frame_of("+y", 1.0).is_err());
        assert!(frame_of("+y/+y", 1.0).is_err());
    }
}
