//! Reading a corpus's shape model back from its files, for
//! model-guided registration ([`crate::register::prior`]) and the
//! release's figures.
//!
//! A model is named by the corpus folder, its `model/` folder or the
//! `shape-model.npz` itself (schemas/tables.md, "The shape model"). The
//! `.npz` holds the arrays; `model.json` beside it says how faces are
//! aligned onto the mean (rigid when it is absent, the default of
//! `[model]`) and the faces' total variance. The reader checks every
//! shape and index against the others, so a damaged or foreign archive is
//! an error that names the file and the array, never a panic.

use super::ShapeModel;
use crate::error::{Error, Result};
use crate::geometry::tps::Alignment;
use crate::io::npz;
use std::path::{Path, PathBuf};

/// The model file's name inside `model/`.
pub const NPZ: &str = "shape-model.npz";

/// A shape model as read from a corpus.
#[derive(Debug, Clone)]
pub struct ModelFile {
    /// The `.npz` it was read from.
    pub path: PathBuf,
    /// The model (mean and components in float32 precision, as written).
    pub model: ShapeModel,
    /// The reference vertex of each model vertex, strictly increasing.
    pub vertices: Vec<u32>,
    /// The model's triangles, over model vertices.
    pub triangles: Vec<[u32; 3]>,
}

/// The `.npz` that `path` names: the file itself, or `model/shape-model.npz`
/// under a corpus folder, or `shape-model.npz` in a `model/` folder.
pub fn npz_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        let inner = path.join("model").join(NPZ);
        if inner.is_file() {
            return inner;
        }
        return path.join(NPZ);
    }
    path.to_path_buf()
}

/// Reads the model that `path` names (see [`npz_path`]).
pub fn read(path: &Path) -> Result<ModelFile> {
    let file = npz_path(path);
    if !file.is_file() {
        return Err(Error::input(
            path.display().to_string(),
            format!(
                "no shape model here (looked for {}); give a corpus folder built with [model] enabled, its model/ folder or its {NPZ}",
                file.display()
            ),
        ));
    }
    let arrays = npz::read(&file)?;
    let (alignment, total) = description(&file)?;
    from_arrays(file, &arrays, alignment, total)
}

/// The model held by `arrays` (as [`npz::parse`] returns them) of the
/// `.npz` at `file` (named in errors), aligned by `alignment`, with the
/// faces' total variance `total` (the variances' sum when `None`).
pub fn from_arrays(
    file: PathBuf,
    arrays: &[(String, crate::io::npy::NpyArray)],
    alignment: Alignment,
    total: Option<f64>,
) -> Result<ModelFile> {
    let name = file.display().to_string();
    let bad = |m: String| Error::input(name.clone(), format!("{m}; rebuild the corpus"));
    let get = |key: &str| {
        arrays
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, a)| a)
            .ok_or_else(|| bad(format!("no array `{key}` (schemas/tables.md)")))
    };
    let (mean, comps, vars, verts, tris) = (
        get("mean")?,
        get("components")?,
        get("variances")?,
        get("vertices")?,
        get("triangles")?,
    );
    let nv = match mean.shape[..] {
        [n, 3] if n > 0 => n,
        _ => {
            return Err(bad(format!(
                "`mean` has shape {:?}, not (V, 3)",
                mean.shape
            )))
        }
    };
    let k = match vars.shape[..] {
        [k] => k,
        _ => {
            return Err(bad(format!(
                "`variances` has shape {:?}, not (K,)",
                vars.shape
            )))
        }
    };
    if comps.shape[..] != [k, nv, 3] {
        return Err(bad(format!(
            "`components` has shape {:?}, not ({k}, {nv}, 3) as `variances` and `mean` say",
            comps.shape
        )));
    }
    if verts.shape[..] != [nv] {
        return Err(bad(format!(
            "`vertices` has shape {:?}, not ({nv},)",
            verts.shape
        )));
    }
    let finite = |d: &[f64]| d.iter().all(|x| x.is_finite());
    if !(finite(&mean.data) && finite(&comps.data)) {
        return Err(bad("a mean or component value is not finite".into()));
    }
    if let Some(v) = vars.data.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return Err(bad(format!("a variance is {v}; every one must be > 0")));
    }
    let as_index = |x: f64, what: &str, bound: f64| {
        if x.fract() == 0.0 && x >= 0.0 && x < bound {
            Ok(x as u32)
        } else {
            Err(bad(format!("{what} {x} is not an index below {bound}")))
        }
    };
    let vertices: Vec<u32> = verts
        .data
        .iter()
        .map(|&x| as_index(x, "vertex", u32::MAX as f64))
        .collect::<Result<_>>()?;
    if vertices.windows(2).any(|w| w[0] >= w[1]) {
        return Err(bad("`vertices` is not strictly increasing".into()));
    }
    if tris.shape.len() != 2 || tris.shape[1] != 3 {
        return Err(bad(format!(
            "`triangles` has shape {:?}, not (T, 3)",
            tris.shape
        )));
    }
    let triangles: Vec<[u32; 3]> = tris
        .data
        .chunks_exact(3)
        .map(|t| {
            Ok([
                as_index(t[0], "triangle corner", nv as f64)?,
                as_index(t[1], "triangle corner", nv as f64)?,
                as_index(t[2], "triangle corner", nv as f64)?,
            ])
        })
        .collect::<Result<_>>()?;
    let points = |d: &[f64]| {
        d.chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect::<Vec<_>>()
    };
    let components = comps.data.chunks_exact(3 * nv).map(points).collect();
    let variances = vars.data.clone();
    let total_variance = total.unwrap_or_else(|| variances.iter().sum());
    Ok(ModelFile {
        path: file,
        model: ShapeModel {
            mean: points(&mean.data),
            components,
            variances,
            total_variance,
            alignment,
        },
        vertices,
        triangles,
    })
}

/// The alignment and total variance that `model.json` beside `npz` gives
/// (rigid and none without one).
fn description(npz: &Path) -> Result<(Alignment, Option<f64>)> {
    let json = npz.with_file_name("model.json");
    if !json.is_file() {
        return Ok((Alignment::Rigid, None));
    }
    let text = std::fs::read_to_string(&json).map_err(|e| Error::io(&json, e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        Error::input(
            json.display().to_string(),
            format!("not JSON ({e}); rebuild the corpus"),
        )
    })?;
    let alignment = match v.pointer("/params/alignment").and_then(|a| a.as_str()) {
        None => Alignment::Rigid,
        Some(s) => s
            .parse()
            .map_err(|m: String| Error::input(json.display().to_string(), m))?,
    };
    Ok((
        alignment,
        v.get("total_variance_mm2").and_then(|t| t.as_f64()),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::npz::{Array, Values};

    /// A fresh scratch folder for one test.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fc-model-file-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("cannot create a scratch folder");
        d
    }

    fn arrays(nv: usize, k: usize) -> Vec<Array> {
        vec![
            Array {
                name: "mean".into(),
                shape: vec![nv, 3],
                values: Values::F32((0..3 * nv).map(|i| i as f32).collect()),
            },
            Array {
                name: "components".into(),
                shape: vec![k, nv, 3],
                values: Values::F32((0..3 * nv * k).map(|i| (i % 7) as f32).collect()),
            },
            Array {
                name: "variances".into(),
                shape: vec![k],
                values: Values::F64((0..k).map(|i| 4.0 / (i + 1) as f64).collect()),
            },
            Array {
                name: "vertices".into(),
                shape: vec![nv],
                values: Values::U32((0..nv as u32).map(|v| 2 * v + 1).collect()),
            },
            Array {
                name: "triangles".into(),
                shape: vec![1, 3],
                values: Values::U32(vec![0, 1, 2]),
            },
        ]
    }

    #[test]
    fn a_written_model_reads_back_from_any_of_its_names() {
        let d = scratch("names");
        std::fs::create_dir_all(d.join("model")).unwrap();
        let npz_file = d.join("model").join(NPZ);
        npz::write(&npz_file, &arrays(4, 2)).unwrap();
        std::fs::write(
            d.join("model/model.json"),
            r#"{"params": {"alignment": "similarity"}, "total_variance_mm2": 7.5}"#,
        )
        .unwrap();
        for p in [d.clone(), d.join("model"), npz_file] {
            let m = read(&p).unwrap();
            assert_eq!(m.model.n_vertices(), 4);
            assert_eq!(m.model.n_components(), 2);
            assert_eq!(m.model.mean[1], [3.0, 4.0, 5.0]);
            assert_eq!(m.model.components[1][0], [5.0, 6.0, 0.0]);
            assert_eq!(m.model.variances, vec![4.0, 2.0]);
            assert_eq!(m.model.total_variance, 7.5);
            assert_eq!(m.model.alignment, Alignment::Similarity);
            assert_eq!(m.vertices, vec![1, 3, 5, 7]);
            assert_eq!(m.triangles, vec![[0, 1, 2]]);
        }
    }

    #[test]
    fn damaged_models_are_named_errors() {
        let d = scratch("damaged");
        let e = read(&d).unwrap_err().to_string();
        assert!(e.contains("no shape model here"), "{e}");
        let f = d.join(NPZ);
        type Damage = Box<dyn Fn(&mut Vec<Array>)>;
        let cases: Vec<(Damage, &str)> = vec![
            (
                Box::new(|a| a.retain(|x| x.name != "variances")),
                "no array `variances`",
            ),
            (
                Box::new(|a| a[1].shape = vec![3, 4, 3]),
                "`components` has shape",
            ),
            (
                Box::new(|a| a[2].values = Values::F64(vec![1.0, 0.0])),
                "every one must be > 0",
            ),
            (
                Box::new(|a| a[3].values = Values::U32(vec![1, 1, 2, 3])),
                "strictly increasing",
            ),
            (
                Box::new(|a| a[4].values = Values::U32(vec![0, 1, 9])),
                "triangle corner 9",
            ),
        ];
        for (damage, needle) in cases {
            let mut a = arrays(4, 2);
            if needle.contains("shape") {
                a[1].values = Values::F32(vec![0.0; 36]);
            }
            damage(&mut a);
            npz::write(&f, &a).unwrap();
            let e = read(&f).unwrap_err().to_string();
            assert!(e.contains(needle), "expected `{needle}` in: {e}");
        }
    }
}
